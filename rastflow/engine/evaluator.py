"""Interpreted evaluation of a compiled model over a flat slot list ("env").

An :class:`Evaluator` serves one run: it holds the run's discrete states, modes and held
discrete outputs (``self.held``) and recomputes everything else per call, calling each
block's kernels with the argument slots resolved at compile time.
"""

from __future__ import annotations

import hashlib
import math
import operator
import os
from collections.abc import Callable

import numpy as np

from rastflow.errors import BlockError, RastflowError, SolverError, reraise_interrupt
from rastflow.model.compiled import CompiledBlock, CompiledModel
from rastflow.recording.base import ChannelSpec


def stream_seed(seed: int, path: str) -> np.random.SeedSequence:
    """The random stream of block ``path`` in a run seeded ``seed`` (stable across machines)."""
    key = int.from_bytes(hashlib.sha256(path.encode()).digest()[:8], "little")
    return np.random.SeedSequence(entropy=seed, spawn_key=(key,))


def draw_into(model: CompiledModel, seed: int, env: list,
              x0: np.ndarray | None = None) -> None:
    """Each drawing block's per-run values (:meth:`Block.draw`, from the stream of
    ``path + "/draw"``, independent of its noise stream) into its parameter slots; a
    value named after one of the block's continuous states is an offset added to its
    initial value in ``x0`` (a random start about a trim)."""
    for blk in model.blocks:
        names = blk.block.drawn
        if not names:
            continue
        rng = np.random.Generator(np.random.PCG64(stream_seed(seed, blk.path + "/draw")))
        values = blk.block.draw(rng)
        if set(values) != set(names):
            raise RastflowError(f"block `{blk.path}`: draw() returned {sorted(values)}, "
                                f"not the names in `drawn` {sorted(names)}")
        slots = {}
        for kernel in blk.kernels:
            for (source, name), slot in zip(kernel.spec.args, kernel.arg_slots,
                                            strict=False):
                if source == "param":
                    slots[name] = slot
        starts = {}
        cursor = blk.x_slice[0]
        for state in blk.block.states:
            size = max(1, math.prod(state.shape))
            starts[state.name] = (cursor, size)
            cursor += size
        for name, value in values.items():
            given = np.asarray(value, dtype=float)
            if name in starts:
                first, size = starts[name]
                if given.size != size:
                    raise RastflowError(f"block `{blk.path}`: draw() gave {given.size} "
                                        f"value(s) for state `{name}`, which has {size}")
                if x0 is not None:
                    x0[first:first + size] += given.reshape(size)
                continue
            if name not in slots:
                continue    # drawn but read by no kernel
            old = env[slots[name]]
            if isinstance(old, np.ndarray):
                if given.size != old.size:
                    raise RastflowError(f"block `{blk.path}`: draw() gave {given.size} "
                                        f"value(s) for `{name}`, whose derived value has "
                                        f"{old.size}")
                new = given.reshape(old.shape)
                new.setflags(write=False)
                env[slots[name]] = new
            else:
                env[slots[name]] = float(value)


#: hits a noisy block's stream is drawn ahead (a buffer refilled when used up). Drawing
#: ahead changes no draw: a PCG64 stream gives the same numbers however many are taken
#: at once (tested), so a block's k-th hit sees the same values in every driver.
NOISE_AHEAD = 4096


class NoiseStreams:
    """Every noisy block's seeded standard-normal stream (:func:`stream_seed`), drawn
    :data:`NOISE_AHEAD` hits ahead into ``buf``: rows ``first[bi]`` to ``first[bi] +
    count[bi]`` are block ``bi``'s noise slots (``slots``, in order), one column per hit,
    ``cursor[bi]`` the next hit's column. The Python evaluator (:meth:`take`) and the
    compiled loops (which read the arrays in place and return when a buffer is used up)
    share them, so a run's draws do not depend on where its hits run."""

    def __init__(self, model: CompiledModel, seed: int):
        n_blocks = len(model.blocks)
        self.first = np.zeros(n_blocks, dtype=np.int64)
        self.count = np.zeros(n_blocks, dtype=np.int64)
        self.slots: list[int] = []
        self.rngs: dict[int, np.random.Generator] = {}
        for bi, blk in enumerate(model.blocks):
            self.first[bi] = len(self.slots)
            if blk.block.noise and blk.noise_slots:
                self.count[bi] = len(blk.noise_slots)
                self.slots.extend(blk.noise_slots)
                self.rngs[bi] = np.random.Generator(np.random.PCG64(stream_seed(seed,
                                                                                blk.path)))
        self.buf = np.zeros((max(1, len(self.slots)), NOISE_AHEAD))
        self.cursor = np.full(n_blocks, NOISE_AHEAD, dtype=np.int64)  # empty: drawn on use

    def refill(self, bi: int) -> None:
        a, k = int(self.first[bi]), int(self.count[bi])
        self.buf[a:a + k, :] = self.rngs[bi].standard_normal((NOISE_AHEAD, k)).T
        self.cursor[bi] = 0

    def refill_used(self) -> None:
        """Draw the next buffer of every block whose buffer is used up."""
        for bi in self.rngs:
            if self.cursor[bi] >= NOISE_AHEAD:
                self.refill(bi)

    def take(self, bi: int) -> np.ndarray:
        """Block ``bi``'s draws for its next hit."""
        if self.cursor[bi] >= NOISE_AHEAD:
            self.refill(bi)
        c = int(self.cursor[bi])
        self.cursor[bi] = c + 1
        a, k = int(self.first[bi]), int(self.count[bi])
        return self.buf[a:a + k, c]


def _getter(slots: tuple[int, ...]) -> Callable[[list], tuple]:
    if not slots:
        return lambda env: ()
    if len(slots) == 1:
        (i,) = slots
        return lambda env: (env[i],)
    return operator.itemgetter(*slots)


def _flat(values) -> np.ndarray:
    return np.concatenate([np.atleast_1d(np.asarray(v, dtype=float)).reshape(-1)
                           for v in values]) if values else np.zeros(0)


class Evaluator:
    """Outputs, derivatives, discrete updates and event functions of one run.

    ``backend`` picks how the continuous part is evaluated: ``interpreted`` (a loop over
    the schedule: the reference), ``python`` (generated flat code, identical results) or
    ``numba`` (the generated code compiled; see :mod:`rastflow.codegen.jit`). Major times (sample
    hits, discrete updates, events) always run through the schedule in Python.
    """

    def __init__(self, model: CompiledModel, seed: int, backend: str = "interpreted"):
        self.model = model
        self.backend = backend
        self.held = list(model.env_template)
        #: the run's initial state: the model's, plus any drawn offsets
        self.x0 = np.array(model.x0, dtype=float)
        draw_into(model, seed, self.held, self.x0)
        xd0 = model.xd0
        for info in model.dstates:
            self.held[info.slot] = (float(xd0[info.start]) if not info.shape else
                                    xd0[info.start:info.start + math.prod(info.shape)]
                                    .reshape(info.shape).copy())
        self.x_first, self.x_last = model.x_slots
        self.scalar_states = all(not s.shape for s in model.states)
        self.state_views = [(s.slot, s.start, s.shape) for s in model.states]
        self.cont_out = []
        self.all_out = []
        self.derivs = []
        self.events = []
        for call in model.output_calls():
            outs = call.output_slots
            contiguous = outs == tuple(range(outs[0], outs[0] + len(outs)))
            entry = (call.bi, call.output.spec.fn, _getter(call.output.arg_slots),
                     outs, 1 if len(outs) == 1 else (2 if contiguous else 0))
            self.all_out.append(entry)
            if not call.discrete:
                self.cont_out.append(entry)
        for bi, blk in enumerate(model.blocks):
            if blk.derivative is not None:
                self.derivs.append((bi, blk.derivative.spec.fn,
                                    _getter(blk.derivative.arg_slots),
                                    len(blk.derivative.out_slots) == 1))
            if blk.crossings is not None:
                self.events.append((bi, blk.crossings.spec.fn, _getter(blk.crossings.arg_slots),
                                    len(blk.directions)))
        #: per event function: (block index, index within the block, direction)
        self.event_index = [(bi, j, model.blocks[bi].directions[j])
                            for bi, _fn, _get, n in self.events for j in range(n)]
        self.directions = np.array([d for _, _, d in self.event_index], dtype=int)
        self.fire_at_start = np.array([model.blocks[bi].block.zero_crossings[j].fire_at_start
                                       for bi, j, _ in self.event_index], dtype=bool)
        self.terminal = np.array([model.blocks[bi].block.zero_crossings[j].terminal
                                  for bi, j, _ in self.event_index], dtype=bool)
        self.noise = NoiseStreams(model, seed)
        self._gen_outputs = None
        self._gen_major = None
        self._writable: list[tuple[int, int]] | None = None
        self._hit_sync: dict[tuple[frozenset[int], str], list[tuple[int, int]]] = {}
        self._update_getters = {bi: _getter(blk.update.arg_slots)
                                for bi, blk in enumerate(model.blocks) if blk.update is not None}
        self._hit_masks: dict[frozenset[int], list[bool]] = {}
        self._hit_plans: dict[frozenset[int], list] = {}
        self.jit = None
        #: compiled or generated fixed-step loops by solver name: f(x, t0_ns, dt_ns, n, p, d)
        self.steps: dict = {}
        #: the same loops with their log ticks inside, by solver name (numba only; see
        #: rastflow.engine.stepping._compiled_ticks)
        self.ticks: dict = {}
        self.p = self.d = None
        self.check_kernel_returns()       # before any generated or compiled code runs
        if backend in ("python", "numba"):
            from rastflow.codegen.generate import generate

            code = generate(model, "python")
            gen_rhs, self._gen_outputs, rk4, euler = code.functions()
            self._gen_major = code.namespace().get("major")
            held = self.held
            if rk4 is not None:
                self.steps = {"rk4": lambda x, t0, dt, n, p, d: rk4(x, t0, dt, n, held),
                              "euler": lambda x, t0, dt, n, p, d: euler(x, t0, dt, n, held)}
            interpreted = self._interpreted_rhs

            def rhs(t, x):
                try:
                    return gen_rhs(t, x, held)
                except Exception as exc:
                    reraise_interrupt(exc)
                    # the reference path raises the same error, with the block named
                    return interpreted(t, x)

            self.rhs = rhs
        if backend == "numba":
            from rastflow.codegen.jit import JitModel

            self.jit = JitModel.for_model(model)
            self.p = self.jit.params(self.held)
            self.d = self.jit.held(self.held)
            self.steps = {"rk4": self.jit.rk4_steps, "euler": self.jit.euler_steps}
            self.ticks = {"rk4": self.jit.rk4_ticks, "euler": self.jit.euler_ticks}
            jit_rhs, p, d = self.jit.rhs, self.p, self.d
            interpreted = self._interpreted_rhs

            def rhs_jit(t, x):
                try:
                    return jit_rhs(t, x, p, d)
                except Exception as exc:
                    reraise_interrupt(exc)
                    _raise_if_uncompilable(exc)
                    return interpreted(t, x)

            self.rhs = rhs_jit

    def sync_held(self) -> None:
        """Copy the held values that discrete updates, outputs and event resets write into
        the jitted code's array (after hits and events); the others never change."""
        if self.jit is None:
            return
        self._sync(self._writable_pairs())

    def pull_held(self) -> None:
        """The reverse of :meth:`sync_held`: held values the compiled code wrote (sample hits
        run inside a compiled loop) back into ``held``."""
        d, held = self.d, self.held
        for i, slot in self._writable_pairs():
            held[slot] = float(d[i])

    def _writable_pairs(self) -> list[tuple[int, int]]:
        """(index in d, env slot) of the held values discrete blocks and resets write."""
        if self._writable is None:
            d_index = {slot: i for i, slot in enumerate(self.jit.layout.d_slots)}
            slots = set()
            for blk in self.model.blocks:
                if blk.discrete:
                    slots.update(blk.output_slots)
                for kernel in (blk.update, blk.reset):
                    if kernel is not None:
                        slots.update(kernel.out_slots)
                slots.update(blk.mode_slots)
            self._writable = [(d_index[s], s) for s in sorted(slots) if s in d_index]
        return self._writable

    def _sync(self, pairs: list[tuple[int, int]]) -> None:
        d, held = self.d, self.held
        for i, slot in pairs:
            value = held[slot]
            d[i] = float(value) if not isinstance(value, np.ndarray) else np.nan

    def _sync_hits(self, hits: frozenset[int], kind: str) -> None:
        """:meth:`sync_held` for what the blocks in ``hits`` just wrote (``output`` or
        ``update``)."""
        if self.jit is None:
            return
        key = (hits, kind)
        pairs = self._hit_sync.get(key)
        if pairs is None:
            d_index = {slot: i for i, slot in enumerate(self.jit.layout.d_slots)}
            slots = set()
            for bi in hits:
                blk = self.model.blocks[bi]
                if kind == "output":
                    slots.update(blk.output_slots)
                elif blk.update is not None:
                    slots.update(blk.update.out_slots)
            pairs = self._hit_sync[key] = [(d_index[s], s) for s in sorted(slots)
                                           if s in d_index]
        self._sync(pairs)

    def use_compiled_crossings(self) -> None:
        """Evaluate event functions with the compiled ``crossings`` (checked to compile)."""
        jit, p, d = self.jit, self.p, self.d
        n = len(self.event_index)

        def crossings(t, x):
            g = np.empty(n)
            jit.crossings(t, x, p, d, g)
            return g

        self.crossings = crossings

    @property
    def has_events(self) -> bool:
        return bool(self.event_index)

    # -- continuous part ----------------------------------------------------------------
    def _load_states(self, env: list, x: np.ndarray) -> None:
        if self.scalar_states:
            env[self.x_first:self.x_last] = x.tolist()
        else:
            for slot, start, shape in self.state_views:
                if shape:
                    env[slot] = x[start:start + math.prod(shape)].reshape(shape)
                else:
                    env[slot] = float(x[start])

    def _outputs(self, env: list, plan) -> None:
        bi = -1
        try:
            for bi, fn, get, outs, form in plan:  # noqa: B007 - read in except
                if form == 1:                 # one output
                    env[outs[0]] = fn(*get(env))
                elif form == 2:               # adjacent slots
                    env[outs[0]:outs[-1] + 1] = fn(*get(env))
                else:                         # a block's outputs left by its parts
                    for slot, value in zip(outs, fn(*get(env)), strict=True):
                        env[slot] = value
        except Exception as exc:
            name = getattr(fn, "__name__", "")          # a per-output kernel's own name
            kernel = name if name.startswith("output_") else "output"
            raise self._block_error(bi, kernel, env, exc) from exc

    def continuous_env(self, t: float, x: np.ndarray) -> list:
        """The env at (t, x) with continuous outputs computed and discrete ones held."""
        env = self.held.copy()
        env[0] = t
        self._load_states(env, x)
        if self._gen_outputs is not None:
            try:
                self._gen_outputs(t, x, env)
                return env
            except Exception as exc:  # redo on the reference path, which names the block
                reraise_interrupt(exc)
        self._outputs(env, self.cont_out)
        return env

    def rhs(self, t: float, x: np.ndarray) -> np.ndarray:
        """dx/dt at (t, x), with discrete outputs held (replaced per instance by the
        generated code of the python and numba backends)."""
        return self._interpreted_rhs(t, x)

    def _interpreted_rhs(self, t: float, x: np.ndarray) -> np.ndarray:
        env = self.held.copy()
        env[0] = t
        self._load_states(env, x)
        self._outputs(env, self.cont_out)
        dx: list = []
        bi = -1
        try:
            for bi, fn, get, single in self.derivs:  # noqa: B007 - read in except
                if single:
                    dx.append(fn(*get(env)))
                else:
                    dx.extend(fn(*get(env)))
        except Exception as exc:
            raise self._block_error(bi, "derivative", env, exc) from exc
        if self.scalar_states:
            return np.array(dx, dtype=float)
        return _flat(dx)

    # -- events -------------------------------------------------------------------------
    def crossings(self, t: float, x: np.ndarray) -> np.ndarray:
        """All event function values at (t, x), in ``event_index`` order."""
        return self.crossings_from_env(self.continuous_env(t, x))

    def crossings_from_env(self, env: list) -> np.ndarray:
        """Event function values from an env whose outputs are already computed."""
        values: list = []
        bi = -1
        try:
            for bi, fn, get, n in self.events:  # noqa: B007 - read in except
                g = fn(*get(env))
                if n == 1:
                    values.append(g)
                else:
                    values.extend(g)
        except Exception as exc:
            raise self._block_error(bi, "crossings", env, exc) from exc
        return np.array(values, dtype=float)

    def apply_event(self, k: int, t: float, x: np.ndarray) -> np.ndarray:
        """Run the ``reset`` kernel of event ``k`` at (t, x); returns the new state vector
        (modes are updated in ``held``)."""
        bi, j, _direction = self.event_index[k]
        blk = self.model.blocks[bi]
        env = self.continuous_env(t, x)
        env[blk.event_slot] = float(j)
        try:
            result = blk.reset.spec.fn(*_getter(blk.reset.arg_slots)(env))
        except Exception as exc:
            raise self._block_error(bi, "reset", env, exc) from exc
        outs = blk.reset.out_slots
        if len(outs) == 1:
            result = (result,)
        x_new = np.array(x, dtype=float)
        n_states = len(blk.state_slots)
        cursor = blk.x_slice[0]
        for value, state in zip(result[:n_states], blk.block.states, strict=True):
            size = max(1, math.prod(state.shape))
            x_new[cursor:cursor + size] = np.asarray(value, dtype=float).reshape(-1)
            cursor += size
        for slot, value in zip(blk.mode_slots, result[n_states:], strict=True):
            self.held[slot] = float(value) if not isinstance(value, np.ndarray) else value
        self.sync_held()
        return x_new

    def event_name(self, k: int) -> str:
        bi, j, _ = self.event_index[k]
        blk = self.model.blocks[bi]
        return f"{blk.path}.{blk.block.zero_crossings[j].name}"

    # -- major times --------------------------------------------------------------------
    def major_outputs(self, t: float, x: np.ndarray, hits: frozenset[int]) -> list:
        """All outputs at a major time; discrete blocks in ``hits`` recompute theirs."""
        if not hits:
            return self.continuous_env(t, x)
        env = self.held.copy()
        env[0] = t
        self._load_states(env, x)
        blocks = self.model.blocks
        for bi in hits:
            if blocks[bi].noise_slots:
                draws = self.noise.take(bi)
                for slot, w in zip(blocks[bi].noise_slots, draws.tolist(), strict=True):
                    env[slot] = w
        done = False
        if self._gen_major is not None:
            mask = self._hit_masks.get(hits)
            if mask is None:
                mask = self._hit_masks[hits] = [bi in hits for bi in range(len(blocks))]
            try:
                self._gen_major(t, x, env, mask)
                done = True
            except Exception as exc:  # redo on the reference path, which names the block
                reraise_interrupt(exc)
        if not done:
            plan = self._hit_plans.get(hits)
            if plan is None:
                plan = self._hit_plans[hits] = [e for e in self.all_out
                                                if not blocks[e[0]].discrete or e[0] in hits]
            self._outputs(env, plan)
        for bi in hits:
            for slot in blocks[bi].output_slots:
                self.held[slot] = env[slot]
        self._sync_hits(hits, "output")
        return env

    def update(self, env: list, hits: frozenset[int]) -> None:
        """Discrete updates of the blocks in ``hits`` (in execution order)."""
        for bi in sorted(hits):
            blk = self.model.blocks[bi]
            if blk.update is None:
                continue
            try:
                result = blk.update.spec.fn(*self._update_getters[bi](env))
            except Exception as exc:
                raise self._block_error(bi, "update", env, exc) from exc
            outs = blk.update.out_slots
            if len(outs) == 1:
                result = (result,)
            for slot, value in zip(outs, result, strict=True):
                self.held[slot] = value if not isinstance(value, np.ndarray) else value.copy()
        self._sync_hits(hits, "update")

    def xd(self) -> np.ndarray:
        return _flat([self.held[s.slot] for s in self.model.dstates])

    def check_kernel_returns(self) -> None:
        """One pass of the output and derivative kernels at t = 0 from the initial state,
        checking that each returns as many values as its block declares (a tuple for one
        scalar output would otherwise travel on as a value, and the error name the block
        downstream; two derivatives for one state make the state vector a list). A kernel
        that raises here is left to the run, which reports it as before."""
        env = self.held.copy()
        env[0] = 0.0
        self._load_states(env, self.x0)
        slot_port = {}
        for blk in self.model.blocks:
            slot_port.update(zip(blk.output_slots, blk.block.outputs, strict=False))
        try:
            for bi, fn, get, outs, form in self.all_out:
                value = fn(*get(env))
                ports = [slot_port.get(s) for s in outs]
                self._check_count(bi, "output", value, [p.name if p else "?" for p in ports],
                                  "output", any(p is not None and p.shape for p in ports))
                if form == 1:
                    env[outs[0]] = value
                else:
                    for slot, v in zip(outs, value, strict=True):
                        env[slot] = v
            for bi, fn, get, _single in self.derivs:
                blk = self.model.blocks[bi]
                states = list(blk.block.states)
                self._check_count(bi, "derivative", fn(*get(env)), [s.name for s in states],
                                  "state", any(s.shape for s in states))
        except BlockError:
            raise
        except Exception as exc:  # noqa: BLE001 - the run meets it again and names it
            reraise_interrupt(exc)

    def _check_count(self, bi: int, kernel: str, value, names: list[str], what: str,
                     arrays: bool) -> None:
        if arrays:
            return           # an array port or state: its kernel may return a list
        n = len(names)
        many = isinstance(value, tuple | list | np.ndarray)
        got = (len(value) if np.ndim(value) else 1) if many else 1
        if n == 1 and isinstance(value, tuple | list) and len(value) == 1:
            blk = self.model.blocks[bi]
            raise BlockError(f"block `{blk.path}` ({blk.type_name}): its {kernel} kernel "
                             f"returns a one-element {type(value).__name__} for its one "
                             f"{what} ({names[0]}); return the bare value (`return v`, not "
                             f"`return (v,)`)", block=blk.path, kernel=kernel, t=0.0)
        if got != n:
            blk = self.model.blocks[bi]
            raise BlockError(f"block `{blk.path}` ({blk.type_name}): its {kernel} kernel "
                             f"returns {got} value{'s' if got != 1 else ''}, but the block "
                             f"has {n} {what}{'s' if n != 1 else ''} "
                             f"({', '.join(names)})", block=blk.path, kernel=kernel, t=0.0)

    def _block_error(self, bi: int, kernel: str, env: list, exc: Exception) -> BlockError:
        reraise_interrupt(exc)  # a Ctrl-C during a compiled kernel is not the block's fault
        if bi < 0:
            return BlockError(f"evaluation failed: {exc}")
        blk: CompiledBlock = self.model.blocks[bi]
        t = env[0]
        x = [env[s] for s in blk.state_slots]
        u = {p.name: env[s] for p, s in zip(blk.block.inputs, blk.input_slots, strict=True)}
        return BlockError(f"block `{blk.path}` ({blk.type_name}): {kernel} kernel raised "
                          f"{type(exc).__name__}: {exc} at t = {t:.9g} s with inputs {u} and "
                          f"states {x}", block=blk.path, kernel=kernel, t=t, x=x, u=u)


def _raise_if_uncompilable(exc: BaseException) -> None:
    """A model function numba cannot compile is the run's end, in one line: falling back
    to the reference path would run the whole model interpreted (ten times slower, every
    call compiling again) while the summary says numba."""
    from rastflow.codegen.jit import compile_failure

    why = compile_failure(exc)
    if why is not None:
        raise SolverError(why) from None


class LogPlan:
    """Which slots are logged, as channels, and how a row is taken from the env."""

    def __init__(self, model: CompiledModel, signals: tuple[str, ...] | None,
                 fast: tuple[str, ...] = (), every: int = 1):
        """``signals``: what is logged (default every output); with ``every > 1`` only the
        channels (blocks) holding a signal named in ``fast`` are written at every tick, the
        others at every ``every``-th (:attr:`ChannelSpec.every`)."""
        from rastflow.recording.result import normalize_signal_name

        wanted = None
        if signals:
            wanted = {normalize_signal_name(model.aliases.get(s, s)) for s in signals}
        quick = {normalize_signal_name(model.aliases.get(s, s)) for s in fast}
        channels: list[ChannelSpec] = []
        slots: list[int] = []
        shapes: list[tuple[int, ...]] = []
        inferred = {s.slot: s.unit for s in model.signals}   # a `?` port's wired unit
        for blk in model.blocks:
            fields: list[str] = []
            units: list[str] = []
            for port, slot in zip(blk.block.outputs, blk.output_slots, strict=True):
                name = f"{blk.path}.{port.name}"
                if wanted is not None and name not in wanted and blk.path not in wanted:
                    continue
                unit = inferred.get(slot, port.unit)
                unit = "" if unit == "?" else unit
                if port.shape:
                    for idx in np.ndindex(*port.shape):
                        fields.append(f"{port.name}[{','.join(map(str, idx))}]")
                        units.append(unit)
                else:
                    fields.append(port.name)
                    units.append(unit)
                slots.append(slot)
                shapes.append(port.shape)
            if fields:
                kept = every == 1 or blk.path in quick or any(
                    f"{blk.path}.{port.name}" in quick for port in blk.block.outputs)
                channels.append(ChannelSpec(f"/{blk.path}", tuple(fields), tuple(units),
                                            blk.type_name, 1 if kept else every))
        self.channels = tuple(channels)
        self.scalar = all(not s for s in shapes)
        self.slots = tuple(slots)
        self.get = _getter(self.slots)

    def row(self, env: list):
        if self.scalar:
            return self.get(env)
        return _flat(self.get(env))


#: ``auto`` keeps a fixed-step run on the python backend below this many block
#: evaluations per stage (steps x blocks). Chosen from measurements on a 2-core machine:
#: loading numba and a model's cached machine code costs about 0.8 s, which the python
#: backend's per-step cost (7-16 us a step for 4-22 blocks) only repays above roughly a
#: million step-blocks (the mass-spring-damper: 4e4, 0.16 s on python against 0.97 s on
#: numba; the winch servo at dt 1e-4: 4.4e6, 1.42 s against 0.85 s)
AUTO_PYTHON_WORK = 1e6


def resolve_backend(model: CompiledModel, backend: str, steps: float | None = None) -> str:
    """``auto`` -> ``numba`` where installed and the model compiles, else ``python``; the
    environment variable ``RASTFLOW_BACKEND`` can pin what ``auto`` means (the test suite
    pins ``python`` and runs the backend-parametrized tests explicitly). ``steps``, the
    number of steps of a fixed-step run, lets ``auto`` keep a small run on python, whose
    start costs nothing (:data:`AUTO_PYTHON_WORK`)."""
    if backend not in ("auto", "python", "numba", "interpreted"):
        raise SolverError(f"unknown backend `{backend}`; use auto, python, numba or "
                          f"interpreted")
    if backend != "auto":
        return backend
    forced = os.environ.get("RASTFLOW_BACKEND")
    if forced in ("python", "numba", "interpreted"):
        return forced
    if steps is not None and steps * max(len(model.blocks), 1) < AUTO_PYTHON_WORK:
        return "python"
    from rastflow.codegen.generate import generate
    from rastflow.codegen.jit import numba_available

    if numba_available() and generate(model, "numba").jittable:
        return "numba"
    return "python"
