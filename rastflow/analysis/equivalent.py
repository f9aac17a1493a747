"""A model as one continuous system, for operating points and linearization.

:class:`Equivalent` evaluates ``dz/dt = F(z, u)`` and ``y = G(z, u)`` at a frozen time ``t``
for ``z = [x, xd]``, the continuous states followed by the discrete ones, with ``u`` a
perturbation summed into named block input ports and ``y`` named signals:

* every block's output kernel runs in execution order, the discrete blocks' too (their
  outputs follow their states and inputs at once: the sample-and-hold is left out);
* a continuous block's state moves at its ``derivative``;
* a discrete block's state moves at ``(update(xd, inputs) - xd) / T``, ``T`` its period:
  the forward-Euler reading of its difference equation, exact in the rest points (they are
  the update's fixed points) and, for linearization, accurate while the loop's crossover
  stays well below the sample rate. What it leaves out is the hold's delay of about T/2:
  a phase lag of ``omega T / 2`` (4.5 degrees at 25 Hz for a 2 kHz controller), which
  :mod:`rastflow.analysis.linear` states beside every margin;
* noise draws are zero (their mean); modes (stick/slip, end stops) stay as the model holds
  them.

An input may also *open* a port: the port then reads the operating-point value of its
driver plus ``u`` instead of the driver, so a loop is cut there and the driver's signal is the
loop's return.

The evaluation takes complex values where every kernel on the path does (plain arithmetic,
numpy's elementary functions), which :mod:`rastflow.analysis.linear` uses for complex-step
derivatives; a kernel that cannot (``math.sqrt``, comparisons) raises ``TypeError``.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass

import numpy as np

from rastflow.errors import RastflowError
from rastflow.model.compiled import CompiledModel
from rastflow.recording.result import normalize_signal_name


class AnalysisError(RastflowError):
    """A port, signal or state named for analysis does not exist, or cannot be used."""


class AnalysisNameError(AnalysisError):
    """A port or signal the caller named (``--in``, ``--out``, ``--open-at``) that does not
    exist, or cannot be used: a usage error, exit 2."""

    exit_code = 2


@dataclass(frozen=True)
class PortInput:
    """A perturbation summed into (or, ``opened``, replacing) block input ``path.port``."""

    name: str
    block: int
    port: str
    driver_slot: int
    slot: int
    opened: bool
    unit: str


def discrete_states(model: CompiledModel) -> list[tuple[object, np.ndarray]]:
    """The discrete states of ``z`` (modes such as stick/slip are held, not states here):
    each ``StateInfo`` with its indices into ``model.xd0``."""
    modes = {s for blk in model.blocks for s in blk.mode_slots}
    out = []
    for info in model.dstates:
        if info.slot in modes:
            continue
        n = math.prod(info.shape) if info.shape else 1
        out.append((info, np.arange(info.start, info.start + n)))
    return out


def z_index(model: CompiledModel) -> np.ndarray:
    """The indices into ``model.xd0`` of the discrete part of ``z``."""
    parts = [idx for _info, idx in discrete_states(model)]
    return np.concatenate(parts) if parts else np.zeros(0, dtype=int)


def _entries(model: CompiledModel):
    """(name, unit, StateInfo) per entry of ``z``."""
    cont = [("", "1", None)] * model.n_states
    for info in model.states:
        n = math.prod(info.shape) if info.shape else 1
        for k in range(n):
            cont[info.start + k] = (info.name if n == 1 else f"{info.name}[{k}]", info.unit, info)
    disc = []
    for info, idx in discrete_states(model):
        for k in range(idx.size):
            disc.append((info.name if idx.size == 1 else f"{info.name}[{k}]", info.unit, info))
    return cont + disc


def state_names(model: CompiledModel) -> list[str]:
    """One name per entry of ``z = [x, xd]`` (``block.state`` or ``block.state[i]``)."""
    return [name for name, _u, _i in _entries(model)]


def state_units(model: CompiledModel) -> list[str]:
    return [unit for _n, unit, _i in _entries(model)]


def state_atols(model: CompiledModel) -> np.ndarray:
    return np.array([(info.atol or 0.0) if info is not None else 0.0
                     for _n, _u, info in _entries(model)])


def z_of(model: CompiledModel) -> np.ndarray:
    """The model's initial ``z``."""
    return np.concatenate([np.asarray(model.x0, float),
                           np.asarray(model.xd0, float)[z_index(model)]])


def with_z(model: CompiledModel, z: np.ndarray) -> CompiledModel:
    """``model`` starting from ``z`` (``x0`` and the discrete part of ``xd0`` replaced)."""
    import dataclasses

    n_x = model.n_states
    xd0 = np.array(model.xd0, dtype=float)
    xd0[z_index(model)] = z[n_x:]
    return dataclasses.replace(model, x0=np.array(z[:n_x], dtype=float), xd0=xd0)


def find_port(model: CompiledModel, name: str) -> tuple[int, str]:
    """(block index, port) of input port ``name`` (``block.port``, ``sub/block.port`` or
    ``sub.block.port``), with a did-you-mean."""
    key = normalize_signal_name(name)
    if "." in key:
        path, port = key.rsplit(".", 1)
        for bi, blk in enumerate(model.blocks):
            if blk.path == path and any(p.name == port for p in blk.block.inputs):
                return bi, port
    ports = [f"{b.path}.{p.name}" for b in model.blocks for p in b.block.inputs]
    near = difflib.get_close_matches(key, ports, n=1)
    hint = f"; did you mean `{near[0]}`?" if near else ""
    raise AnalysisNameError(f"no block input port `{name}`{hint}")


class Equivalent:
    """``F(z, u)`` and ``G(z, u)`` of ``model`` at time ``t`` (see the module docstring)."""

    def __init__(self, model: CompiledModel, *, t: float = 0.0, inputs=(), opened=(),
                 outputs=()):
        self.model, self.t = model, float(t)
        self.n_x = model.n_states
        self._discrete = discrete_states(model)
        self.n_d = int(sum(idx.size for _i, idx in self._discrete))
        self.n = self.n_x + self.n_d
        template = list(model.env_template)
        for blk in model.blocks:
            for s in blk.noise_slots:
                template[s] = 0.0
        self.inputs: list[PortInput] = []
        extra = model.n_slots
        by_block: dict[int, dict[str, int]] = {}
        for name, is_open in [(n, False) for n in inputs] + [(n, True) for n in opened]:
            bi, port = find_port(model, name)
            blk = model.blocks[bi]
            k = [p.name for p in blk.block.inputs].index(port)
            spec = blk.block.inputs[k]
            if spec.shape:
                raise AnalysisNameError(f"input port `{name}` carries a {spec.shape} array; "
                                    f"linearization takes scalar ports")
            if port in by_block.get(bi, {}):
                raise AnalysisNameError(f"port `{name}` is named twice")
            by_block.setdefault(bi, {})[port] = extra
            self.inputs.append(PortInput(f"{blk.path}.{port}", bi, port, blk.input_slots[k],
                                         extra, is_open, spec.unit))
            template.append(0.0)
            extra += 1
        self.template = template
        self.outputs = []
        for name in outputs:
            try:
                self.outputs.append(model.signal(name))
            except KeyError as exc:
                raise AnalysisNameError(str(exc.args[0])) from None
        # per block: its kernels with the perturbed ports' slots replaced
        feeds: dict[int, list[int]] = {}
        for k, inp in enumerate(self.inputs):
            feeds.setdefault(inp.block, []).append(k)
        self._feeds = feeds
        self._plan = []
        self._derivs = []
        self._updates = []
        for call in model.output_calls():
            self._plan.append((call.bi, _output_fn(call),
                               _slots(call.output, by_block.get(call.bi, {})),
                               call.output.out_slots))
        for bi, blk in enumerate(model.blocks):
            remap = by_block.get(bi, {})
            if blk.derivative is not None and not blk.discrete:
                self._derivs.append((blk.derivative.spec.fn, _slots(blk.derivative, remap),
                                     blk.x_slice))
            if blk.update is not None and blk.discrete:
                self._updates.append((blk.update.spec.fn, _slots(blk.update, remap),
                                      blk.update.out_slots, blk.period_ns * 1e-9))
        self._dslot = {}
        base = self.n_x
        for info, idx in self._discrete:
            self._dslot[info.slot] = (base, idx.size, info.shape)
            base += idx.size
        self.op = np.zeros(len(self.inputs))   # operating values of the opened ports' drivers
        self.z0 = z_of(model)

    def at(self, z: np.ndarray) -> Equivalent:
        """Fix the operating values of the opened ports' drivers at ``z`` (u = 0)."""
        env = self._env(z, np.zeros(len(self.inputs)), driven_only=True)
        self.op = np.array([float(np.real(env[inp.driver_slot])) for inp in self.inputs])
        return self

    def _load(self, env: list, z: np.ndarray) -> None:
        for info in self.model.states:
            if info.shape:
                n = math.prod(info.shape)
                env[info.slot] = z[info.start:info.start + n].reshape(info.shape)
            else:
                env[info.slot] = z[info.start]
        for slot, (i, n, shape) in self._dslot.items():
            env[slot] = z[i:i + n].reshape(shape) if shape else z[i]

    def _feed(self, env: list, bi: int, u, driven_only: bool = False) -> None:
        for k in self._feeds.get(bi, ()):
            inp = self.inputs[k]
            base = env[inp.driver_slot] if (driven_only or not inp.opened) else self.op[k]
            env[inp.slot] = base + u[k]

    def _env(self, z: np.ndarray, u: np.ndarray, driven_only: bool = False) -> list:
        env = self.template.copy()
        env[0] = self.t
        self._load(env, z)
        for bi, fn, slots, outs in self._plan:
            self._feed(env, bi, u, driven_only)
            result = fn(*[env[s] for s in slots])
            if len(outs) == 1:
                env[outs[0]] = result
            else:
                for slot, value in zip(outs, result, strict=True):
                    env[slot] = value
        for bi in self._feeds:      # inputs without feedthrough: drivers computed later
            self._feed(env, bi, u, driven_only)
        return env

    def evaluate(self, z: np.ndarray, u: np.ndarray | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
        """``(dz/dt, y)`` at ``z`` with input perturbations ``u`` (default zero)."""
        cplx = np.iscomplexobj(z) or (u is not None and np.iscomplexobj(u))
        u = np.zeros(len(self.inputs)) if u is None else u
        env = self._env(z, u)
        dz = np.zeros(self.n, dtype=complex if cplx else float)
        for fn, slots, (a, b) in self._derivs:
            result = fn(*[env[s] for s in slots])
            if isinstance(result, tuple):
                dz[a:b] = np.concatenate([np.atleast_1d(np.asarray(r)).reshape(-1)
                                          for r in result])
            else:
                dz[a:b] = np.asarray(result).reshape(-1)
        for fn, slots, outs, period in self._updates:
            result = fn(*[env[s] for s in slots])
            if len(outs) == 1:
                result = (result,)
            for slot, value in zip(outs, result, strict=True):
                where = self._dslot.get(slot)
                if where is None:
                    continue
                i, n, shape = where
                new = np.asarray(value).reshape(-1)
                dz[i:i + n] = (new - z[i:i + n]) / period
        y = np.array([env[s.slot] for s in self.outputs],
                     dtype=complex if cplx else float).reshape(-1)
        return dz, y


def _output_fn(blk):
    """An output call's kernel, or the arithmetic its ``inline_source`` hook gives the
    generated code (the sum's, which unlike the kernel takes complex values)."""
    kernel = blk.output
    hook = getattr(blk.block, "inline_source", None)
    if hook is None:
        return kernel.spec.fn
    refs = [f"a{i}" for i in range(len(kernel.arg_slots))]
    source = hook(kernel.spec.name, refs)
    if source is None:
        return kernel.spec.fn
    # the names inlined sources call (an expression's numpy functions, min, max, abs)
    names = {"__builtins__": {}, "np": np, "abs": abs, "min": min, "max": max}
    return eval(compile(f"lambda {', '.join(refs)}: {source}", "<inline>", "eval"), names)


def _slots(kernel, remap: dict[str, int]) -> tuple[int, ...]:
    slots = list(kernel.arg_slots)
    if remap:
        names = [name if source == "input" else None for source, name in kernel.spec.args]
        names += list(kernel.spec.varargs)
        for i, name in enumerate(names):
            if name in remap:
                slots[i] = remap[name]
    return tuple(slots)
