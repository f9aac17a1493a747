"""The block protocol.

A block is a class that *declares* what it has and *computes* through pure kernels:

* ``inputs`` / ``outputs``: :class:`Port` (name, SI unit, shape);
* ``states``: continuous :class:`State` (name, unit, absolute-tolerance scale);
* ``discrete_states`` and :meth:`Block.sample_time` for a block updated at sample hits;
* ``feedthrough``: the inputs that reach an output in the same instant: a tuple (every
  output reads them), or a dict ``{output: (inputs...)}`` naming per output which inputs it
  reads (an output the dict leaves out reads none);
* ``Params``: a frozen dataclass of :func:`param` fields, each declaring its unit;
* ``noise``: names of standard-normal draws a discrete block's output and update kernels
  receive, fresh at each sample hit (from a random stream
  the engine derives from the run seed and the block's path).

Kernels are plain functions (staticmethods) named ``output``, ``derivative`` and ``update``
(and, for blocks with zero-crossing events, ``crossings`` and ``reset``: ``reset`` receives
``event``, the index of the crossing that fired, and returns the new continuous states
followed by the new modes).
Their arguments are bound **by name** once, at compile time: ``t``, state names, discrete
state names, input names, numeric parameter names, ``noise`` names (discrete blocks) and a final
``*args`` meaning "every remaining input, in port order". They return the outputs (resp.
state derivatives, new discrete states) in declaration order: a tuple, or a bare value when
there is exactly one (a one-element tuple is refused at the start of a run, naming the
block). Kernels hold no objects, dicts or mutation, so generated flat code can call them and
numba can compile them unchanged. The engine owns every state.

A kernel's helper that calls a library numba cannot compile (filterpy, say) names the
compiled backend's stand-in with :func:`compiled_as`: the generated Python calls the helper,
numba compiles the stand-in, which must compute the same values (a test of the block
checks it against the helper).

The output kernel may read only feedthrough inputs: its signature *is* the check
(``compile_model`` rejects an output kernel that names an input not declared feedthrough).
A block may also compute an output ``y`` alone in a kernel ``output_y`` (returning that one
value); ``output`` then computes the outputs left, in declaration order. Each such kernel
is its own call in the execution order, placed after the inputs its outputs read, so a
state read-out next to a feedthrough output closes no false algebraic loop. A kernel may
read only the inputs declared for *every* output it computes.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from rastflow.errors import RegistryError

#: parameter kinds. ``float`` and ``array`` are numeric and reach kernels; the others are
#: structural (they shape ports or pick kernels) and never reach a kernel.
NUMERIC_KINDS = ("float", "array")
STRUCTURAL_KINDS = ("choice", "int", "bool", "str", "path", "extra")
#: ``extra``: the block's undeclared parameters, gathered by the compiler (a block class
#: names the field in ``extra_params``); never written in a diagram by this name


@dataclass(frozen=True)
class Port:
    """A block input or output. ``unit`` is an SI unit string (``"N"``, ``"m^3/s"``, ``"1"``)."""

    name: str
    unit: str = "1"
    shape: tuple[int, ...] = ()
    doc: str = ""

    @property
    def size(self) -> int:
        return math.prod(self.shape)


@dataclass(frozen=True)
class State:
    """A continuous or discrete state; ``atol`` is its absolute-tolerance scale (same unit):
    the tolerance a variable-step run uses is ``atol * simulation.atol / 1e-9`` (1e-9, the
    default ``simulation.atol``, is the reference a block author declares against), so the
    diagram's ``atol`` tightens or loosens every state. ``atol_absolute``: ``atol`` is the
    tolerance itself (a value the user wrote, e.g. an integrator's ``atol`` parameter).
    None: the diagram's ``simulation.atol``."""

    name: str
    unit: str = "1"
    shape: tuple[int, ...] = ()
    atol: float | None = None
    doc: str = ""
    atol_absolute: bool = False

    @property
    def size(self) -> int:
        return math.prod(self.shape)


@dataclass(frozen=True)
class ZeroCrossing:
    """An event function of a block: the ``crossings`` kernel returns one value per declared
    crossing; the event fires when it crosses zero in ``direction`` (+1 rising, -1 falling,
    0 both). The solver locates the crossing and calls the block's ``reset`` kernel."""

    name: str
    direction: int = 0
    doc: str = ""
    #: fire at t = 0 (and after a jump of the inputs) when the function already lies past
    #: zero in ``direction``: for conditions such as "drive beyond breakaway" that must act
    #: even if they never cross during the run. Off for plain state indicators.
    fire_at_start: bool = False
    #: end the run where this event fires (after its reset): a touchdown, a target reached.
    #: The run's last logged row is at the event, and its status says which event ended it.
    terminal: bool = False


@dataclass(frozen=True)
class SameUnit:
    """Unit rule: these ports (input or output names of the block) carry one unit (a sum's
    inputs and output, a lag's input and output). See :meth:`Block.unit_rules`."""

    ports: tuple[str, ...]


@dataclass(frozen=True)
class UnitProduct:
    """Unit rule: ``unit(out) = unit * prod(unit(port) ** power)`` over ``factors``
    ((input name, power), ...): a gain written with a unit, an integrator (``unit`` s), a
    product or a quotient. Known factors give ``out``; a known ``out`` and all factors but
    one give that one."""

    out: str
    factors: tuple[tuple[str, float], ...]
    unit: str = "1"


@dataclass(frozen=True)
class UnitFunction:
    """Unit rule: ``unit(out) = fn({input: unit})`` once every input in ``inputs`` has a
    unit (an expression's dimensions). ``fn`` returns a unit string, or raises
    ``ValueError`` with what does not fit."""

    out: str
    inputs: tuple[str, ...]
    fn: Callable[[dict[str, str]], str]


@dataclass(frozen=True)
class SampleTime:
    """Period and offset (s) of a discrete block's sample hits ``offset + k * period``."""

    period: float
    offset: float = 0.0


def compiled_as(stand_in: Callable[..., Any]) -> Callable[[Any], Any]:
    """Decorate a kernel's helper whose compiled form is ``stand_in``: the numba backend
    compiles ``stand_in`` wherever a kernel calls the helper; every other backend calls the
    helper itself. For a helper numba cannot compile (one calling a library, or memoized);
    ``stand_in`` takes the same arguments and returns the same values."""
    def mark(helper):
        helper.__rastflow_compiled__ = stand_in
        return helper
    return mark


def param(unit: str = "1", doc: str = "", default: Any = dataclasses.MISSING, *,
          kind: str = "float", choices: tuple[str, ...] | None = None,
          min: float | None = None, max: float | None = None,  # noqa: A002 - domain words
          positive: bool = False, nonnegative: bool = False, shape: tuple[int, ...] | None = None):
    """Declare a parameter field: its SI unit, meaning, default and validity.

    ``kind`` is ``float`` (default), ``array`` (1-D float array, e.g. table data), or a
    structural kind: ``choice`` (one of ``choices``), ``int``, ``bool``, ``str``, ``path``
    (a file, resolved relative to the diagram that names it).
    """
    if kind not in NUMERIC_KINDS + STRUCTURAL_KINDS:
        raise ValueError(f"unknown parameter kind {kind!r}")
    if kind == "choice" and not choices:
        raise ValueError("a choice parameter needs `choices`")
    meta = {"unit": unit, "doc": doc, "kind": kind, "choices": choices, "min": min, "max": max,
            "positive": positive, "nonnegative": nonnegative, "shape": shape}
    if isinstance(default, (list, np.ndarray)):
        value = tuple(default)
        return dataclasses.field(default_factory=lambda: value, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def param_meta(field: dataclasses.Field) -> dict[str, Any]:
    meta = dict(field.metadata)
    meta.setdefault("unit", "1")
    meta.setdefault("doc", "")
    meta.setdefault("kind", "float")
    return meta


def numeric_param_units(params_type: type, values: dict[str, Any]) -> dict[str, str]:
    """The SI unit of each numeric parameter of the ``Params`` dataclass ``params_type``
    whose resolved value is in ``values`` (``""`` for a dimensionless one); a unit another
    parameter chooses (``@unit``, ``@unit/s``) is that parameter's value, left out where it
    is not a unit (``?``, not a string)."""
    fields = {f.name: f for f in dataclasses.fields(params_type)}
    out: dict[str, str] = {}
    for name in values:
        if name not in fields:
            continue
        meta = param_meta(fields[name])
        if meta["kind"] not in ("float", "array"):
            continue
        unit = str(meta["unit"])
        if unit.startswith("@"):  # unit chosen by another parameter (`unit: N`)
            ref, _, suffix = unit[1:].partition("/")
            base = values.get(ref)
            if not isinstance(base, str) or base == "?":
                continue
            unit = (f"({base})/{suffix}" if base != "1" else f"1/{suffix}") if suffix \
                else base
        out[name] = "" if unit == "1" else unit
    return out


@dataclass(frozen=True)
class Params:
    """Base of every block's parameter dataclass; validates declared constraints.

    Subclasses add :func:`param` fields and may extend :meth:`validate` (raise ValueError
    with a message naming the field).
    """

    def __post_init__(self) -> None:
        for fld in dataclasses.fields(self):
            meta = param_meta(fld)
            value = getattr(self, fld.name)
            kind = meta["kind"]
            if kind == "float":
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise ValueError(f"`{fld.name}` must be a number, not {value!r}")
                value = float(value)
                object.__setattr__(self, fld.name, value)
                if not math.isfinite(value):
                    raise ValueError(f"`{fld.name}` must be finite, not {value}")
                _check_bounds(fld.name, value, meta)
            elif kind == "array":
                arr = np.asarray(value, dtype=float)
                if arr.ndim != 1 or (meta.get("shape") and arr.shape != tuple(meta["shape"])):
                    raise ValueError(f"`{fld.name}` must be a 1-D list of numbers")
                if not np.all(np.isfinite(arr)):
                    raise ValueError(f"`{fld.name}` must hold finite numbers")
                for item in arr:
                    _check_bounds(fld.name, float(item), meta)
                arr.setflags(write=False)
                object.__setattr__(self, fld.name, arr)
            elif kind == "choice" and value not in meta["choices"]:
                raise ValueError(f"`{fld.name}` must be one of {', '.join(meta['choices'])}, "
                                 f"not {value!r}")
            elif kind == "int" and (isinstance(value, bool) or not isinstance(value, int)):
                raise ValueError(f"`{fld.name}` must be an integer, not {value!r}")
            elif kind == "bool" and not isinstance(value, bool):
                raise ValueError(f"`{fld.name}` must be true or false, not {value!r}")
            elif kind in ("str", "path") and not isinstance(value, str):
                raise ValueError(f"`{fld.name}` must be a string, not {value!r}")
            elif kind == "extra" and not isinstance(value, tuple):
                raise ValueError(f"`{fld.name}` is gathered from the block's other "
                                 f"parameters; it is not written by name")
            if kind == "int":
                _check_bounds(fld.name, value, meta)
        self.validate()

    def validate(self) -> None:
        """Cross-field checks; override in subclasses."""

    def __reduce__(self):
        return (_rebuild_params, (type(self), {f.name: getattr(self, f.name)
                                               for f in dataclasses.fields(self)}))


def _rebuild_params(cls, values):
    return cls(**values)


def _check_bounds(name: str, value: float, meta: dict[str, Any]) -> None:
    if meta.get("positive") and not value > 0:
        raise ValueError(f"`{name}` must be positive, not {value:g}")
    if meta.get("nonnegative") and not value >= 0:
        raise ValueError(f"`{name}` must not be negative, not {value:g}")
    if meta.get("min") is not None and value < meta["min"]:
        raise ValueError(f"`{name}` must be at least {meta['min']:g}, not {value:g}")
    if meta.get("max") is not None and value > meta["max"]:
        raise ValueError(f"`{name}` must be at most {meta['max']:g}, not {value:g}")


@dataclass(frozen=True)
class NoParams(Params):
    """For blocks without parameters."""


class Block:
    """Base class of every block. See the module docstring for the protocol.

    Subclasses set the class attributes below; a block whose ports depend on its structural
    parameters sets ``self.inputs`` etc. in ``__init__`` (after calling ``super().__init__``).
    """

    type_name: ClassVar[str] = ""
    Params: ClassVar[type[Params]] = NoParams
    inputs: tuple[Port, ...] = ()
    outputs: tuple[Port, ...] = ()
    states: tuple[State, ...] = ()
    discrete_states: tuple[State, ...] = ()
    feedthrough: tuple[str, ...] | dict[str, tuple[str, ...]] = ()
    noise: tuple[str, ...] = ()
    #: event-driven discrete variables (a friction mode, a contact flag): changed only by
    #: the ``reset`` kernel when one of ``zero_crossings`` fires, held otherwise.
    modes: tuple[State, ...] = ()
    zero_crossings: tuple[ZeroCrossing, ...] = ()
    #: derived kernel arguments drawn afresh in every run by :meth:`draw`
    drawn: tuple[str, ...] = ()
    #: the name of a ``kind="extra"`` field that takes every parameter the block does not
    #: declare, as (name, SI value, SI unit) (the ``expr`` block's named constants)
    extra_params: ClassVar[str | None] = None
    #: ``inline_source`` gives valid numba code too (else it serves generated Python only)
    inline_numba: ClassVar[bool] = False

    def __init__(self, params: Params | None = None):
        self.params = params if params is not None else self.Params()

    # -- declarations that may depend on parameters ------------------------------------
    def sample_time(self) -> SampleTime | None:
        """The sample time of a discrete block (default: ``period``/``offset`` parameters)."""
        if not self.discrete_states and not hasattr(self.params, "period"):
            return None
        period = getattr(self.params, "period", None)
        if period is None:
            raise RegistryError(f"block type `{self.type_name}` has discrete states but no "
                                f"`period` parameter; override sample_time()")
        return SampleTime(float(period), float(getattr(self.params, "offset", 0.0)))

    def initial(self) -> dict[str, Any]:
        """Initial continuous and discrete state values (default zero); YAML ``initial:``
        overrides them per state."""
        return {}

    def derived(self) -> dict[str, Any]:
        """Extra numeric kernel arguments computed once from the parameters (e.g. a table
        read from a file). Keys must not clash with other argument names."""
        return {}

    def draw(self, rng: np.random.Generator) -> dict[str, Any]:
        """Per-run random values of some of the :meth:`derived` kernel arguments (random
        wave phases, a drawn start time), from the block's own seeded stream ``rng``: the
        engine calls it once at the start of every run, after :meth:`derived`, and the
        values replace the derived ones of the same names (same shapes) for that run; a
        value named after one of the block's continuous states is an offset added to
        its initial value (a random start about a trim). A block that draws lists the
        names in ``drawn``. Analyses without a seed (steady
        state, linearization) see :meth:`derived`'s values."""
        return {}

    def unit_rules(self) -> list[SameUnit | UnitProduct | UnitFunction]:
        """How the units of ports declared ``?`` (the unit of what they are wired to)
        follow from the others: the compiler infers units along wires with them, checks
        the diagram as far as its units allow and lists what stays unresolved. Default:
        none (each port's unit is what it declares)."""
        return []

    def breakpoints(self, t_end: float) -> list[float]:
        """Times in [0, t_end] where this block's outputs are discontinuous in t (a step,
        a table breakpoint); variable-step solvers stop on them."""
        return []

    def kernel(self, name: str) -> Callable | None:
        """The kernel function ``name`` (``output``, ``output_<port>``, ``derivative``,
        ``update``, ``crossings``, ``reset``) or None."""
        fn = getattr(type(self), name, None)
        return fn if callable(fn) else None

    def numeric_params(self) -> dict[str, Any]:
        """Numeric parameters (floats and arrays) by name, plus :meth:`derived` values."""
        out: dict[str, Any] = {}
        for fld in dataclasses.fields(self.params):
            if param_meta(fld)["kind"] in NUMERIC_KINDS:
                out[fld.name] = getattr(self.params, fld.name)
        out.update(self.derived())
        return out

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.params!r})"


@dataclass(frozen=True)
class KernelSpec:
    """A kernel with its arguments resolved to sources.

    ``args`` is a tuple of ``(source, name)`` with source one of ``t``, ``state``,
    ``dstate``, ``mode``, ``input``, ``param``, ``noise``, ``event``; ``varargs`` lists the
    inputs passed through a trailing ``*args``.
    """

    name: str
    fn: Callable
    args: tuple[tuple[str, str], ...]
    varargs: tuple[str, ...] = ()


def output_reads(block: Block) -> dict[str, tuple[str, ...]]:
    """Each output's feedthrough inputs, from ``feedthrough`` (checked to name the block's
    own ports)."""
    inputs = [p.name for p in block.inputs]
    outputs = [p.name for p in block.outputs]
    declared = block.feedthrough
    if isinstance(declared, dict):
        for out in declared:
            if out not in outputs:
                raise RegistryError(f"block type `{block.type_name}`: `feedthrough` names "
                                    f"`{out}`, which is not an output")
        reads = {o: tuple(declared.get(o, ())) for o in outputs}
    else:
        reads = {o: tuple(declared) for o in outputs}
    for out, names in reads.items():
        for name in names:
            if name not in inputs:
                of = f"of `{out}` " if isinstance(declared, dict) else ""
                raise RegistryError(f"block type `{block.type_name}`: `feedthrough` {of}"
                                    f"names `{name}`, which is not an input")
    return reads


def output_groups(block: Block) -> list[tuple[str, tuple[str, ...]]]:
    """The block's output calls as (kernel name, the outputs it computes): an
    ``output_<port>`` kernel for each output that has one, in port order, then ``output``
    for the outputs left (if any)."""
    groups: list[tuple[str, tuple[str, ...]]] = []
    rest: list[str] = []
    for port in block.outputs:
        name = f"output_{port.name}"
        if block.kernel(name) is not None:
            groups.append((name, (port.name,)))
        else:
            rest.append(port.name)
    if rest:
        groups.append(("output", tuple(rest)))
    return groups


def group_reads(block: Block, outputs: tuple[str, ...],
                reads: dict[str, tuple[str, ...]] | None = None) -> tuple[str, ...]:
    """The inputs a call computing ``outputs`` may read: those declared for every one of
    them (in input order)."""
    reads = output_reads(block) if reads is None else reads
    return tuple(p.name for p in block.inputs
                 if all(p.name in reads[o] for o in outputs))


def bind_kernel(block: Block, kernel_name: str,
                outputs: tuple[str, ...] | None = None) -> KernelSpec | None:
    """Resolve a kernel's argument names against the block's declarations. ``outputs``:
    for an output kernel, the outputs it computes (default: every output)."""
    fn = block.kernel(kernel_name)
    if fn is None:
        return None
    sources: dict[str, str] = {"t": "t"}

    def add(names, source):
        for name in names:
            if name in sources:
                raise RegistryError(f"block type `{block.type_name}`: name `{name}` is used "
                                    f"twice (as {sources[name]} and {source})")
            sources[name] = source

    add([s.name for s in block.states], "state")
    add([s.name for s in block.discrete_states], "dstate")
    add([s.name for s in block.modes], "mode")
    add([p.name for p in block.inputs], "input")
    add(block.numeric_params(), "param")
    is_output = kernel_name == "output" or kernel_name.startswith("output_")
    if kernel_name == "update" or is_output:
        add(block.noise, "noise")
    if kernel_name == "reset":
        add(["event"], "event")
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError) as exc:  # pragma: no cover - builtins
        raise RegistryError(f"cannot inspect kernel `{kernel_name}` of `{block.type_name}`: "
                            f"{exc}") from None
    args: list[tuple[str, str]] = []
    varargs: tuple[str, ...] = ()
    for p in sig.parameters.values():
        if p.kind is inspect.Parameter.VAR_POSITIONAL:
            named = {a for _, a in args}
            varargs = tuple(port.name for port in block.inputs if port.name not in named)
            continue
        if p.kind not in (inspect.Parameter.POSITIONAL_ONLY,
                          inspect.Parameter.POSITIONAL_OR_KEYWORD):
            raise RegistryError(f"kernel `{kernel_name}` of block type `{block.type_name}` "
                                f"takes `{p.name}` by keyword; kernels take positional "
                                f"arguments only")
        if p.name not in sources:
            import difflib

            near = difflib.get_close_matches(p.name, sources, n=1)
            hint = f"; did you mean `{near[0]}`?" if near else ""
            raise RegistryError(f"kernel `{kernel_name}` of block type `{block.type_name}` "
                                f"takes `{p.name}`, which is not a state, input or numeric "
                                f"parameter of the block{hint}")
        args.append((sources[p.name], p.name))
    if is_output:
        computes = tuple(p.name for p in block.outputs) if outputs is None else outputs
        declared = output_reads(block)
        allowed = group_reads(block, computes, declared)
        reads = [a for s, a in args if s == "input"] + list(varargs)
        for name in reads:
            if name not in allowed:
                which = (f"`{kernel_name}` kernel" if kernel_name != "output"
                         else "output kernel")
                lacking = [o for o in computes if name not in declared[o]]
                if len(computes) == len(block.outputs) and \
                        not isinstance(block.feedthrough, dict):
                    extra = ""
                elif len(lacking) < len(computes):
                    extra = (f" for {', '.join(f'`{o}`' for o in lacking)}, which it also "
                             f"computes (give the outputs that read it their own "
                             f"`output_<port>` kernels)")
                else:
                    extra = f" for {', '.join(f'`{o}`' for o in lacking)}"
                raise RegistryError(f"{which} of block type `{block.type_name}` reads "
                                    f"input `{name}`, which is not declared in "
                                    f"`feedthrough`{extra}")
    return KernelSpec(kernel_name, fn, tuple(args), varargs)


def check_block_class(cls: type[Block]) -> None:
    """Static checks on a block class, run when it registers."""
    if not cls.type_name:
        raise RegistryError(f"block class {cls.__qualname__} has no `type_name`")
    if not (isinstance(cls.Params, type) and issubclass(cls.Params, Params)
            and dataclasses.is_dataclass(cls.Params)):
        raise RegistryError(f"block type `{cls.type_name}`: `Params` must be a frozen "
                            f"dataclass subclassing rastflow.Params")
    for fld in dataclasses.fields(cls.Params):
        meta = fld.metadata
        if "unit" not in meta or not meta.get("doc"):
            raise RegistryError(f"block type `{cls.type_name}`: parameter `{fld.name}` must be "
                                f"declared with param(unit, doc)")
