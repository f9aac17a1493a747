"""Generated flat model code: one function for the right-hand side, one for the outputs.

From the compiled schedule, :func:`generate` writes Python source in which the state vector
is unpacked to locals and each block kernel is called with positional floats, in execution
order: no dicts, attribute look-ups or per-block allocation in the hot path. Parameters and
held discrete values are *arguments*, never baked-in constants, so ``--set``, sweeps and
batches reuse one compiled function; the source depends only on the diagram's structure
(its :attr:`GeneratedCode.key`).

Two dialects of the same schedule:

``python``
    ``rhs(t, x, e) -> dx`` and ``outputs(t, x, e)``, where ``e`` is the evaluator's slot list
    (parameters and held discrete values live there); states come in as ``x.tolist()``.
``numba``
    ``rhs(t, x, p, d) -> dx`` and ``outputs(t, x, p, d, y)`` over float64 arrays (``p`` the
    numeric parameters, flat; ``d`` the held discrete values), compiled with ``numba.njit``.

Both call the very same kernel functions with the same arguments in the same order as the
interpreted evaluator, so the python dialect reproduces it bit for bit.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import importlib
import inspect
import textwrap
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rastflow.model.compiled import CompiledModel


@dataclass(frozen=True)
class Layout:
    """Where each env slot lives for the array (numba) dialect."""

    p_slots: tuple[int, ...]                 # env slots of numeric parameters, in p order
    p_offsets: tuple[tuple[int, int], ...]   # (start, stop) in the flat p array per p slot
    d_slots: tuple[int, ...]                 # env slots of held values, in d order
    signal_slots: tuple[int, ...]            # env slots of output ports, in y order


@dataclass(frozen=True)
class GeneratedCode:
    """Generated source and what it needs; picklable (functions are rebuilt from source)."""

    dialect: str
    source: str
    kernels: tuple[tuple[str, str, str], ...]     # (global name, module, qualname)
    layout: Layout
    key: str
    jittable: bool = True
    reasons: tuple[str, ...] = field(default_factory=tuple)

    def functions(self) -> tuple[Any, Any, Any, Any]:
        """(rhs, outputs, rk4_steps, euler_steps) -- the last two None where not generated
        -- compiled once per process and cached by :attr:`key`."""
        ns = self.namespace()
        return ns["rhs"], ns["outputs"], ns.get("rk4_steps"), ns.get("euler_steps")

    def namespace(self) -> dict[str, Any]:
        """Every generated function by name (``major`` too where the model has discrete
        blocks), executed once per process and cached by :attr:`key`."""
        cached = _FUNCTIONS.get((self.dialect, self.key))
        if cached is None:
            namespace: dict[str, Any] = {"np": np}
            for name, module, qualname in self.kernels:
                namespace[name] = _resolve(module, qualname)
            code = compile(self.source, f"<rastflow generated {self.dialect} {self.key[:12]}>",
                           "exec")
            exec(code, namespace)  # noqa: S102 - our own generated source
            cached = namespace
            _FUNCTIONS[(self.dialect, self.key)] = cached
        return cached


_FUNCTIONS: dict[tuple[str, str], dict[str, Any]] = {}


def _resolve(module: str, qualname: str):
    obj: Any = importlib.import_module(module)
    for part in qualname.split("."):
        obj = getattr(obj, part)
    return obj


@functools.cache
def kernel_source_hash(fn) -> str:
    """Hash of a kernel's source (for cache keys: edit a kernel, get new code)."""
    try:
        text = inspect.getsource(fn)
    except (OSError, TypeError):
        text = f"{fn.__module__}:{fn.__qualname__}"
    return hashlib.sha256(text.encode()).hexdigest()[:16]


_SAFE_NODES = (ast.Expression, ast.BinOp, ast.UnaryOp, ast.Name, ast.Load, ast.Constant,
               ast.Tuple, ast.Add, ast.Sub, ast.Mult, ast.Div, ast.USub, ast.UAdd, ast.Pow)


@functools.cache
def _inline_template(fn) -> tuple[ast.expr, tuple[str, ...]] | None:
    """The returned expression of a kernel whose body is one ``return`` of arithmetic on its
    arguments and constants (a gain, a spring, a state read-out), or None."""
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(fn)))
    except (OSError, TypeError, SyntaxError):
        return None
    func = tree.body[0] if tree.body else None
    if not isinstance(func, ast.FunctionDef) or func.decorator_list not in ([], ) and not all(
            isinstance(d, ast.Name) and d.id == "staticmethod" for d in func.decorator_list):
        return None
    body = [st for st in func.body
            if not (isinstance(st, ast.Expr) and isinstance(st.value, ast.Constant))]
    if len(body) != 1 or not isinstance(body[0], ast.Return) or body[0].value is None:
        return None
    args = tuple(a.arg for a in func.args.args)
    if func.args.vararg or func.args.kwonlyargs or func.args.defaults:
        return None
    expr = ast.Expression(body[0].value)
    for node in ast.walk(expr):
        if not isinstance(node, _SAFE_NODES):
            return None
        if isinstance(node, ast.Name) and node.id not in args:
            return None
    return expr, args


def inline_expression(fn, refs: list[str]) -> str | None:
    """``fn``'s returned expression with its arguments replaced by ``refs`` (parenthesized
    so the operations, and so the rounding, are exactly the kernel's), or None."""
    template = _inline_template(fn)
    if template is None:
        return None
    expr, args = template
    if len(args) != len(refs):
        return None
    mapping = dict(zip(args, refs, strict=True))

    class Substitute(ast.NodeTransformer):
        def visit_Name(self, node):
            return ast.parse(f"({mapping[node.id]})", mode="eval").body

    new = Substitute().visit(ast.parse(ast.unparse(expr), mode="eval"))
    return f"({ast.unparse(new)})"


def _needed_slots(model: CompiledModel, kind: str = "derivative") -> set[int]:
    """Output slots the ``derivative`` (or ``crossings``) kernels depend on, transitively
    through continuous blocks."""
    producer: dict[int, Any] = {}
    for blk in model.output_calls():
        if not blk.discrete:
            for slot in blk.output_slots:
                producer[slot] = blk
    need: set[int] = set()
    stack = [s for blk in model.blocks if getattr(blk, kind) is not None
             for s in getattr(blk, kind).arg_slots]
    while stack:
        slot = stack.pop()
        if slot in need:
            continue
        need.add(slot)
        blk = producer.get(slot)
        if blk is not None:
            stack.extend(blk.output.arg_slots)
            need.update(blk.output_slots)
    return need


def layout_of(model: CompiledModel) -> Layout:
    """Array layout of parameters, held values and signals."""
    x_first, x_last = model.x_slots
    signal_slots = tuple(s.slot for s in model.signals)
    computed = set(range(x_first, x_last)) | {0}
    continuous_out = {s for blk in model.blocks if not blk.discrete for s in blk.output_slots}
    param_slots: list[int] = []
    offsets: list[tuple[int, int]] = []
    cursor = 0
    held: list[int] = []
    template = model.env_template
    param_like: set[int] = set()
    for blk in model.blocks:
        for kernel in blk.kernels:
            for (source, _name), slot in zip(kernel.spec.args, kernel.arg_slots, strict=False):
                if source == "param":
                    param_like.add(slot)
    for slot in sorted(param_like):
        value = template[slot]
        size = int(np.size(value)) if isinstance(value, np.ndarray) else 1
        param_slots.append(slot)
        offsets.append((cursor, cursor + size))
        cursor += size
    for slot in range(len(template)):
        if slot in computed or slot in continuous_out or slot in param_like:
            continue
        held.append(slot)
    return Layout(tuple(param_slots), tuple(offsets), tuple(held), signal_slots)


def structure_key(model: CompiledModel, dialect: str) -> str:
    """Hash of everything the generated source depends on, and nothing else."""
    h = hashlib.sha256(dialect.encode())
    for blk in model.blocks:
        h.update(f"{blk.path}|{blk.discrete}|".encode())
        # every kernel the generated code calls (update: the compiled sample hit)
        for kernel in (blk.output, *blk.output_parts, blk.derivative, blk.crossings,
                       blk.update, blk.reset):
            if kernel is None:
                h.update(b"-")
                continue
            h.update(f"{kernel.spec.fn.__module__}:{kernel.spec.fn.__qualname__}:"
                     f"{kernel_source_hash(kernel.spec.fn)}:{kernel.arg_slots}:"
                     f"{kernel.out_slots}".encode())
            # a block's own inlined source (a sum's signs) is code, not a slot value
            hook = getattr(blk.block, "inline_source", None)
            if hook is not None:
                refs = [f"r{i}" for i in range(len(kernel.arg_slots))]
                h.update(repr(hook(kernel.spec.name, refs)).encode())
    h.update(repr(model.output_order).encode())
    h.update(repr(model.x_slots).encode())
    h.update(repr([(s.slot, s.start, s.shape) for s in model.states]).encode())
    for slot, value in enumerate(model.env_template):
        if isinstance(value, np.ndarray):
            h.update(f"{slot}:{value.shape}".encode())
    return h.hexdigest()


def generate(model: CompiledModel, dialect: str = "python") -> GeneratedCode:
    """Generate the flat ``rhs``/``outputs`` source of ``model`` in ``dialect`` (memoized
    on the model: a run, its backend check and ``rastflow check`` share one generation)."""
    if dialect not in ("python", "numba"):
        raise ValueError(f"unknown dialect {dialect!r}")
    memo = model.__dict__.setdefault("_generated", {})
    if dialect not in memo:
        memo[dialect] = _generate(model, dialect)
    return memo[dialect]


def _generate(model: CompiledModel, dialect: str) -> GeneratedCode:
    layout = layout_of(model)
    key = structure_key(model, dialect)
    kernels: dict[Any, str] = {}
    reasons: list[str] = []

    def kname(fn) -> str:
        if fn not in kernels:
            kernels[fn] = f"k{len(kernels)}_{fn.__qualname__.replace('.', '_')}"
        return kernels[fn]

    x_first, x_last = model.x_slots
    scalar_states = all(not s.shape for s in model.states)
    if not scalar_states and dialect == "numba":
        reasons.append("vector-shaped continuous states")
    p_index = {slot: i for i, slot in enumerate(layout.p_slots)}
    d_index = {slot: i for i, slot in enumerate(layout.d_slots)}
    template = model.env_template
    for slot in layout.d_slots:
        if isinstance(template[slot], np.ndarray) and dialect == "numba":
            reasons.append(f"vector-valued held slot {slot}")

    def ref(slot: int) -> str:
        if slot == 0:
            return "t"
        if x_first <= slot < x_last or slot in computed:
            return f"s{slot}"
        if dialect == "python":
            return f"e[{slot}]"
        if slot in p_index:
            a, b = layout.p_offsets[p_index[slot]]
            return f"p[{a}:{b}]" if isinstance(template[slot], np.ndarray) else f"p[{a}]"
        return f"d[{d_index[slot]}]"

    def call(kernel, blk=None) -> str:
        refs = [ref(s) for s in kernel.arg_slots]
        hook = getattr(blk.block, "inline_source", None) if blk is not None else None
        if dialect == "numba" and hook is not None and getattr(blk.block, "inline_numba",
                                                               False):
            inlined = hook(kernel.spec.name, refs)
            if inlined is not None:
                return inlined
        if dialect == "python":
            inlined = hook(kernel.spec.name, refs) if hook is not None else None
            if inlined is None and not kernel.spec.varargs:
                inlined = inline_expression(kernel.spec.fn, refs)
            if inlined is not None:
                return inlined
        return f"{kname(kernel.spec.fn)}({', '.join(refs)})"

    def unpack_states(lines: list[str]) -> None:
        if not model.states:
            return
        if scalar_states and dialect == "python":
            names = ", ".join(f"s{s.slot}" for s in model.states)
            lines.append(f"    {names}{',' if len(model.states) == 1 else ''} = x.tolist()")
            return
        for s in model.states:
            size = int(np.prod(s.shape)) if s.shape else 1
            if s.shape:
                lines.append(f"    s{s.slot} = x[{s.start}:{s.start + size}]"
                             f".reshape({s.shape!r})")
            else:
                lines.append(f"    s{s.slot} = x[{s.start}]")

    def output_lines(calls, lines: list[str]) -> None:
        for blk in calls:
            lines.append(f"    # {blk.path} ({blk.type_name})")
            outs = blk.output_slots
            target = ", ".join(f"s{s}" for s in outs) + ("," if len(outs) == 1 else "")
            if len(outs) == 1:
                target = f"s{outs[0]}"
            lines.append(f"    {target} = {call(blk.output, blk)}")
            computed.update(outs)

    need = _needed_slots(model)
    calls = model.output_calls()
    cont = [c for c in calls if not c.discrete]
    rhs_blocks = [b for b in cont if any(s in need for s in b.output_slots)]

    # -- rhs --------------------------------------------------------------------------
    computed: set[int] = set()
    sig = "t, x, e" if dialect == "python" else "t, x, p, d"
    lines = [f"def rhs({sig}):"]
    unpack_states(lines)
    output_lines(rhs_blocks, lines)
    parts: list[str] = []
    for blk in model.blocks:
        if blk.derivative is None:
            continue
        n = len(blk.derivative.out_slots)
        names = [f"ds{s}" for s in blk.derivative.out_slots]
        lines.append(f"    # d/dt {blk.path}")
        lines.append(f"    {', '.join(names)}{',' if n == 1 else ''} = {call(blk.derivative)}"
                     if n > 1 else f"    {names[0]} = {call(blk.derivative)}")
        parts.extend(names)
    if dialect == "python":
        if scalar_states:
            lines.append(f"    return np.array(({', '.join(parts)}{',' if len(parts) == 1 else ''}"
                         f"), dtype=np.float64)" if parts else
                         "    return np.zeros(0)")
        else:
            lines.append("    return np.concatenate([np.atleast_1d(np.asarray(v, dtype=np.float64))"
                         f".reshape(-1) for v in ({', '.join(parts)},)])")
    else:
        lines.append(f"    return ({', '.join(parts)}{',' if len(parts) == 1 else ''})")
    rhs_src = "\n".join(lines)
    if dialect == "numba":
        # scalar form: states as arguments, derivatives as a tuple (no heap allocation),
        # so the generated RK4 loop below keeps everything in registers
        state_args = ", ".join(f"s{s.slot}" for s in model.states)
        rhs_src = rhs_src.replace("def rhs(t, x, p, d):", f"def rhs_s(t, {state_args}, p, d):"
                                  if model.states else "def rhs_s(t, p, d):")
        rhs_src = "\n".join(line for line in rhs_src.splitlines()
                            if not line.startswith("    s") or " = x[" not in line)
        rhs_src += "\n\n\n" + _array_rhs(model) + "\n\n\n" + _scalar_steps(model, "numba")
    elif scalar_states and model.states:
        # python dialect: the same scalar form, so fixed-step loops run on Python floats
        # without numpy in the hot path
        state_args = ", ".join(f"s{s.slot}" for s in model.states)
        body = [line for line in rhs_src.splitlines()[1:]
                if not line.endswith("= x.tolist()") and not line.startswith("    return")]
        scalar = [f"def rhs_s(t, {state_args}, e):", *body,
                  f"    return ({', '.join(parts)}{',' if len(parts) == 1 else ''})"]
        rhs_src += "\n\n\n" + "\n".join(scalar) + "\n\n\n" + _scalar_steps(model, "python")

    # -- outputs ----------------------------------------------------------------------
    computed = set()
    sig = "t, x, e" if dialect == "python" else "t, x, p, d, y"
    lines = [f"def outputs({sig}):"]
    unpack_states(lines)
    output_lines(cont, lines)
    slot_to_y = {s: i for i, s in enumerate(layout.signal_slots)}
    for blk in cont:
        for slot in blk.output_slots:
            if dialect == "python":
                lines.append(f"    e[{slot}] = s{slot}")
            else:
                lines.append(f"    y[{slot_to_y[slot]}] = s{slot}")
    if dialect == "numba":
        for blk in model.blocks:
            if blk.discrete:
                for slot in blk.output_slots:
                    lines.append(f"    y[{slot_to_y[slot]}] = d[{d_index[slot]}]")
    lines.append("    return None")
    out_src = "\n".join(lines)

    if dialect == "numba":
        out_src += "\n\n\n" + _crossings_source(model, output_lines, call, unpack_states,
                                                 computed)
        out_src += "\n\n\n" + _reset_source(model, output_lines, call, unpack_states,
                                             computed, d_index)
        out_src += "\n\n\n" + _hit_source(model, output_lines, call, unpack_states,
                                           computed, d_index, slot_to_y)
    elif any(c.discrete for c in calls):
        out_src += "\n\n\n" + _major_source(model, output_lines, unpack_states, computed)

    header = (f'"""Generated by rastflow for `{model.name}` ({dialect}); structure key '
              f'{key[:16]}."""\n')
    source = header + "\n\n" + rhs_src + "\n\n\n" + out_src + "\n"
    specs = tuple((name, fn.__module__, fn.__qualname__) for fn, name in kernels.items())
    return GeneratedCode(dialect, source, specs, layout, key, jittable=not reasons,
                         reasons=tuple(dict.fromkeys(reasons)))


def _schedule_with_hits(model: CompiledModel, output_lines, unpack_states, computed: set[int],
                        lines: list[str], store) -> None:
    """Every block's outputs in schedule order into locals ``s<slot>``: continuous blocks
    always; a discrete block where ``h[block index]`` (a sample hit), its new outputs also
    written to ``store(slot)`` (its held value), else read back from there."""
    computed.clear()
    unpack_states(lines)
    for blk in model.output_calls():
        if not blk.discrete:
            output_lines([blk], lines)
            continue
        body: list[str] = []
        output_lines([blk], body)
        lines.append(f"    if h[{blk.bi}]:")
        lines.extend("    " + line for line in body)
        lines.extend(f"        {store(slot)} = s{slot}" for slot in blk.output_slots)
        lines.append("    else:")
        lines.extend(f"        s{slot} = {store(slot)}" for slot in blk.output_slots)


def _hit_source(model: CompiledModel, output_lines, call, unpack_states, computed: set[int],
                d_index: dict[int, int], slot_to_y: dict[int, int]) -> str:
    """``hit(t, x, p, d, h, y)`` (numba dialect): a sample hit in compiled code. Outputs in
    schedule order, a discrete block recomputing its outputs where ``h[block index]`` (and
    storing them in ``d``, its held values) and holding them otherwise; every signal into
    ``y`` (what a log tick at the hit records); then the updates of the hit blocks, in
    order, into their discrete states in ``d``. The Python evaluator's ``major_outputs``
    and ``update``, for models whose discrete kernels numba compiles."""
    lines = ["def hit(t, x, p, d, h, y):"]
    _schedule_with_hits(model, output_lines, unpack_states, computed, lines,
                        store=lambda slot: f"d[{d_index[slot]}]")
    for blk in model.output_calls():
        lines.extend(f"    y[{slot_to_y[slot]}] = s{slot}" for slot in blk.output_slots)
    for bi, blk in enumerate(model.blocks):
        if not blk.discrete or blk.update is None:
            continue
        outs = blk.update.out_slots
        names = [f"u{bi}_{j}" for j in range(len(outs))]
        lines.append(f"    if h[{bi}]:")
        if len(outs) == 1:
            lines.append(f"        {names[0]} = {call(blk.update)}")
        else:
            lines.append(f"        r{bi} = {call(blk.update)}")
            lines.extend(f"        {n} = r{bi}[{j}]" for j, n in enumerate(names))
        lines.extend(f"        d[{d_index[slot]}] = {n}" for slot, n in zip(outs, names,
                                                                          strict=True))
    lines.append("    return None")
    return "\n".join(lines)


def _major_source(model: CompiledModel, output_lines, unpack_states,
                  computed: set[int]) -> str:
    """``major(t, x, e, h)`` (python dialect): every output at a major time, in schedule
    order, as the interpreted evaluator computes them there: a discrete block recomputes
    its outputs where ``h[block index]`` is true (a sample hit) and holds them otherwise,
    and the continuous blocks after it see the new values. All outputs go to ``e``."""
    lines = ["def major(t, x, e, h):"]
    _schedule_with_hits(model, output_lines, unpack_states, computed, lines,
                        store=lambda slot: f"e[{slot}]")
    for blk in model.output_calls():
        lines.extend(f"    e[{slot}] = s{slot}" for slot in blk.output_slots)
    lines.append("    return None")
    return "\n".join(lines)


def _reading_outputs(model: CompiledModel, kind: str, signature: str, output_lines,
                     unpack_states, computed: set[int]) -> list[str]:
    """The opening lines of a generated function whose ``kind`` kernels (``crossings``,
    ``reset``) read continuous outputs: the states unpacked and only those outputs
    computed."""
    computed.clear()
    need = _needed_slots(model, kind)
    lines = [signature]
    unpack_states(lines)
    output_lines([c for c in model.output_calls() if not c.discrete
                  and any(s in need for s in c.output_slots)], lines)
    return lines


def _crossings_source(model: CompiledModel, output_lines, call, unpack_states,
                      computed: set[int]) -> str:
    """``crossings(t, x, p, d, g)``: every event function into ``g`` (event_index order),
    computing only the continuous outputs they read; lets a compiled loop watch events
    after every step."""
    lines = _reading_outputs(model, "crossings", "def crossings(t, x, p, d, g):",
                             output_lines, unpack_states, computed)
    k = 0
    for blk in model.blocks:
        if blk.crossings is None:
            continue
        n = len(blk.directions)
        lines.append(f"    # events of {blk.path}")
        if n == 1:
            lines.append(f"    g[{k}] = {call(blk.crossings)}")
        else:
            lines.append(f"    c{k} = {call(blk.crossings)}")
            lines.extend(f"    g[{k + j}] = c{k}[{j}]" for j in range(n))
        k += n
    lines.append("    return None")
    return "\n".join(lines)


def _reset_source(model: CompiledModel, output_lines, call, unpack_states, computed: set[int],
                  d_index: dict[int, int]) -> str:
    """``reset_event(k, t, x, p, d)``: event ``k``'s reset (event_index order) at (t, x),
    the new state vector returned and the block's modes written into ``d``, as
    ``Evaluator.apply_event`` does; lets a compiled loop apply the events it locates."""
    lines = _reading_outputs(model, "reset", "def reset_event(k, t, x, p, d):",
                             output_lines, unpack_states, computed)
    lines.append("    xn = x.copy()")
    k = 0
    for blk in model.blocks:
        if blk.crossings is None:
            continue
        for j in range(len(blk.directions)):
            lines.append(f"    {'if' if k == 0 else 'elif'} k == {k}:  # {blk.path} event {j}")
            if blk.reset is None or not blk.reset.out_slots:
                lines.append("        pass  # nothing jumps")
                k += 1
                continue
            if blk.event_slot in d_index:
                lines.append(f"        d[{d_index[blk.event_slot]}] = {float(j)!r}")
            outs = blk.reset.out_slots
            lines.append(f"        r{k} = {call(blk.reset)}")
            values = [f"r{k}[{i}]" for i in range(len(outs))] if len(outs) > 1 else [f"r{k}"]
            cursor = blk.x_slice[0]
            n_states = len(blk.state_slots)
            for value, state in zip(values[:n_states], blk.block.states, strict=True):
                size = int(np.prod(state.shape)) if state.shape else 1
                target = f"xn[{cursor}]" if size == 1 and not state.shape else \
                    f"xn[{cursor}:{cursor + size}]"
                lines.append(f"        {target} = {value}")
                cursor += size
            for slot, value in zip(blk.mode_slots, values[n_states:], strict=True):
                lines.append(f"        d[{d_index[slot]}] = {value}")
            k += 1
    lines.append("    return xn")
    return "\n".join(lines)


def pack_params(model_or_env, layout: Layout, env=None) -> np.ndarray:
    """The flat float64 parameter array of the numba dialect, from an env slot list."""
    env = env if env is not None else model_or_env
    size = layout.p_offsets[-1][1] if layout.p_offsets else 0
    p = np.empty(size)
    for slot, (a, b) in zip(layout.p_slots, layout.p_offsets, strict=True):
        p[a:b] = np.asarray(env[slot], dtype=float).reshape(-1)
    return p


def pack_held(env, layout: Layout) -> np.ndarray:
    """The float64 held-values array of the numba dialect, from an env slot list."""
    return np.array([float(env[s]) if not isinstance(env[s], np.ndarray) else np.nan
                     for s in layout.d_slots], dtype=float)


def _array_rhs(model: CompiledModel) -> str:
    n = model.n_states
    xs = ", ".join(f"x[{i}]" for i in range(n))
    call = f"rhs_s(t, {xs}, p, d)" if n else "rhs_s(t, p, d)"
    lines = ["def rhs(t, x, p, d):", f"    r = {call}", f"    out = np.empty({n})"]
    lines += [f"    out[{i}] = r[{i}]" for i in range(n)]
    lines.append("    return out")
    # the same into a caller's buffer (the compiled Dormand-Prince loop: no allocation)
    lines += ["", "", "def rhs_into(t, x, p, d, out):", f"    r = {call}"]
    lines += [f"    out[{i}] = r[{i}]" for i in range(n)]
    lines.append("    return None")
    return "\n".join(lines)


def _scalar_steps(model: CompiledModel, dialect: str) -> str:
    """RK4 and Euler loops unrolled over the states (same arithmetic, element by element,
    as the array methods in rastflow.solvers, so results agree bit for bit)."""
    n = model.n_states
    xs = [f"x{i}" for i in range(n)]
    extra = "p, d" if dialect == "numba" else "e"

    def call(tvar, args):
        return f"rhs_s({tvar}, {', '.join(args)}, {extra})" if n else f"rhs_s({tvar}, {extra})"

    def names(prefix):
        return [f"{prefix}{i}" for i in range(n)]

    def unpack(prefix):
        return ", ".join(names(prefix)) + ("," if n == 1 else "")

    if dialect == "numba":
        load = [f"    {x} = x[{i}]" for i, x in enumerate(xs)]
        store = [f"    out = np.empty({n})"] + [f"    out[{i}] = {x}" for i, x in enumerate(xs)]
    else:
        load = [f"    {', '.join(xs)}{',' if n == 1 else ''} = x.tolist()"] if n else []
        store = [f"    out = np.array(({', '.join(xs)}{',' if n == 1 else ''}), "
                 f"dtype=np.float64)"]
    rk4 = [f"def rk4_steps(x, t0_ns, dt_ns, n, {extra}):", "    h = dt_ns / 1e9", *load,
           "    for k in range(n):", "        t = (t0_ns + k * dt_ns) / 1e9"]
    if n:
        rk4.append(f"        {unpack('a')} = {call('t', xs)}")
        rk4.append(f"        {unpack('b')} = "
                   f"{call('t + 0.5 * h', [f'{x} + (0.5 * h) * a{i}' for i, x in enumerate(xs)])}")
        rk4.append(f"        {unpack('c')} = "
                   f"{call('t + 0.5 * h', [f'{x} + (0.5 * h) * b{i}' for i, x in enumerate(xs)])}")
        rk4.append(f"        {unpack('e')} = "
                   f"{call('t + h', [f'{x} + h * c{i}' for i, x in enumerate(xs)])}")
        for i, x in enumerate(xs):
            rk4.append(f"        {x} = {x} + (h / 6.0) * (a{i} + 2.0 * b{i} + 2.0 * c{i} + e{i})")
    else:
        rk4.append("        pass")
    rk4 += store + ["    return out"]
    eu = [f"def euler_steps(x, t0_ns, dt_ns, n, {extra}):", "    h = dt_ns / 1e9", *load,
          "    for k in range(n):", "        t = (t0_ns + k * dt_ns) / 1e9"]
    if n:
        eu.append(f"        {unpack('a')} = {call('t', xs)}")
        for i, x in enumerate(xs):
            eu.append(f"        {x} = {x} + h * a{i}")
    else:
        eu.append("        pass")
    eu += store + ["    return out"]
    text = "\n".join(rk4) + "\n\n\n" + "\n".join(eu)
    if dialect == "numba":
        text += "\n\n\n" + _TICKS.format(kind="rk4") + "\n\n\n" + _TICKS.format(kind="euler")
    return text


# The fixed-step loop with its log ticks inside (the numba dialect): the loop of
# rastflow.engine.stepping._ticks_only, compiled, so a run logging at 100 Hz does not go back
# to Python 100 times a simulated second. Text because it calls this module's own fused
# ``{kind}_steps`` and ``outputs`` (direct calls, which LLVM can inline); it is the same for
# every diagram and kept to this one loop. It returns to Python when ``tbuf`` is full (before
# the tick it has no room for), once ``t_ns`` reaches ``stop_ns`` (the progress bar's next
# point), before a slice that would take it past ``max_steps`` steps, at a non-finite state
# (status 2), or where the Python loop stops (status 3: the last step would be shorter than
# ``dt``, the caller's). Its slices (calls of ``{kind}_steps``) are the Python loop's: up to
# the next tick, at most ``max_steps`` steps; so are the times at which it returns for the
# progress bar.
_TICKS = """def {kind}_ticks(x, t_ns, t_end_ns, dt_ns, next_log, period_ns, stop_ns, max_steps,
              p, d, y, cols, ybuf, tbuf):
    rows = 0
    steps = 0
    status = 0
    while t_ns < t_end_ns:
        if t_ns == next_log:
            if rows == tbuf.shape[0]:
                return x, t_ns, next_log, rows, steps, 1
            outputs(t_ns / 1e9, x, p, d, y)
            for j in range(cols.shape[0]):
                ybuf[rows, j] = y[cols[j]]
            tbuf[rows] = t_ns
            rows += 1
            next_log += period_ns
        n = (min(next_log, t_end_ns) - t_ns) // dt_ns
        if n <= 0:
            status = 3
            break
        n = min(n, max_steps)
        if steps > 0 and steps + n > max_steps:
            break
        x = {kind}_steps(x, t_ns, dt_ns, n, p, d)
        t_ns += n * dt_ns
        steps += n
        for i in range(x.shape[0]):
            if not np.isfinite(x[i]):
                return x, t_ns, next_log, rows, steps, 2
        if t_ns >= stop_ns or steps >= max_steps:
            break
    return x, t_ns, next_log, rows, steps, status"""
