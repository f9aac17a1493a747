"""The numba backend: generated model code compiled with ``numba.njit``, and the stepping
loops it runs in.

:class:`JitModel` writes the numba dialect of the generated code (``rhs``, ``outputs``, the
fused fixed-step ``rk4_steps``/``euler_steps``, and ``batch_run`` from
:mod:`rastflow.codegen.loops`) into one module file in the cache folder, named by the
diagram's *structure* key, and compiles it with ``njit(cache=True)``: a second run, or a
run with other parameter values, loads the machine code from disk instead of compiling.
Block kernels are plain Python functions; they (and the helpers they call, e.g.
:mod:`rastflow.numerics`) are compiled as copies with their globals swapped for compiled
versions, so no block is written twice; the copies, and ``rhs_s``, are compiled without a
Python entry point (:mod:`rastflow.codegen.inner`).

The variable-step loops (:mod:`rastflow.codegen.segments`) do not depend on the diagram:
they are compiled once per installation and call the model's functions through their
addresses (:meth:`JitModel.addresses`), so a new diagram compiles only its own functions.
They run between major times (sample hits, breakpoints, t_end), log ticks from their
continuous extension, locate events and apply their resets, and run the sample hits where
the generated ``hit`` compiles (noise draws read from each block's buffered stream).
Otherwise discrete blocks and major-time logging stay in Python, so a block numba cannot
compile (one wrapping filterpy, say) runs in Python at its sample hits while the continuous
plant stays compiled.
"""

from __future__ import annotations

import importlib.util
import os
import sys
import threading
import time
import types
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rastflow.codegen.generate import GeneratedCode, Layout, generate, pack_held, pack_params
from rastflow.codegen.loops import BATCH
from rastflow.errors import RastflowError
from rastflow.model.compiled import CompiledModel

_PRELUDE = "import numpy as np\nfrom numba import prange\n\n"
_SERIAL = ("rhs_s", "rhs", "rhs_into", "outputs", "crossings", "rk4_steps", "euler_steps",
           "rk4_ticks", "euler_ticks", "hit", "reset_event")
#: the model functions the variable-step loops call, in the order of their ``fa``
#: (:mod:`rastflow.codegen.segments`)
_LOOP_FUNCTIONS = ("rhs", "rhs_into", "outputs", "crossings", "reset_event", "hit")
_PARALLEL = ("batch_run",)


def numba_available() -> bool:
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def compile_failure(exc: BaseException) -> str | None:
    """One line for numba failing to compile a model function (``exc`` a numba typing or
    lowering error): what numba could not do, in which kernel, at which line of the file
    that holds it, and what to do; None for any other exception (a kernel raising as it
    runs)."""
    try:
        from numba.core.errors import NumbaError
    except ImportError:
        return None
    if not isinstance(exc, NumbaError):
        return None
    import re

    text = str(exc)
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    reason = next((line for line in lines if not line.startswith("Failed in")),
                  type(exc).__name__)
    reason = re.sub(r"<module '([^']+)' from '[^']+'>", r"\1", reason)
    places = [(os.path.basename(f.split(" @")[0]), n)
              for f, n in re.findall(r'File "([^"]+)", line (\d+)', text)]
    mine = [p for p in places if not p[0].startswith("rastflow_gen_")]
    where = f" ({mine[0][0]}:{mine[0][1]})" if mine else ""
    kernel = re.search(r"function ([\w.]+?)(?:__inner)? at 0x", text)
    what = f"`{kernel.group(1)}`" if kernel else "a model function"
    return (f"numba cannot compile {what}{where}: {reason}; run it with --backend python (or "
            f"make the kernel one numba compiles)")


def cache_dir() -> str:
    """Where generated modules and numba's machine code live (``RASTFLOW_CACHE`` or
    ``~/.cache/rastflow``)."""
    from rastflow.cache import cache_root

    path = os.path.join(cache_root(), "generated")
    os.makedirs(path, exist_ok=True)
    return path


def _jitify(fn, memo: dict, numba):
    """A numba-compiled copy of ``fn`` whose global plain-Python functions are compiled
    copies too (recursively), a helper marked :func:`rastflow.block.compiled_as` replaced
    by its compiled stand-in; modules, constants and numba dispatchers pass through."""
    if fn in memo:
        return memo[fn]
    if hasattr(fn, "py_func"):  # already a dispatcher
        memo[fn] = fn
        return fn
    globs = dict(fn.__globals__)
    for name in fn.__code__.co_names:
        obj = globs.get(name)
        stand_in = getattr(obj, "__rastflow_compiled__", None)     # block.compiled_as
        if stand_in is not None:
            globs[name] = _jitify(stand_in, memo, numba)
        elif isinstance(obj, types.FunctionType) and obj is not fn:
            globs[name] = _jitify(obj, memo, numba)
    copy = types.FunctionType(fn.__code__, globs, fn.__name__, fn.__defaults__,
                              fn.__closure__)
    from rastflow.codegen.inner import inner

    # only compiled code calls the copy: compiled without Python's entry point (a shorter
    # first compile, see rastflow.codegen.inner). A kernel of a block file beside a diagram
    # is compiled under a name of its own (see rastflow._user), which numba's cache cannot
    # locate: compiled afresh per process
    compiled = inner(copy, cache=os.path.isfile(fn.__code__.co_filename))
    memo[fn] = compiled
    globs[fn.__name__] = compiled
    return compiled


@dataclass
class JitModel:
    """The compiled functions of one diagram structure (``rhs``, ``outputs``, the fused
    fixed-step loops, ``batch_run``) and their addresses for the shared variable-step loops."""

    code: GeneratedCode
    module: Any
    compile_s: float
    _addresses: dict = field(default_factory=dict, repr=False)

    @property
    def layout(self) -> Layout:
        return self.code.layout

    def __getattr__(self, name: str):
        if name in _SERIAL + _PARALLEL:
            return getattr(self.module, name)
        raise AttributeError(name)

    def addresses(self, crossings: bool, reset: bool, hit: bool,
                  method: str | None = None) -> np.ndarray:
        """The ``fa`` of the variable-step loops: the addresses of the model's functions,
        each compiled for the loops' types (``segments.SIGNATURES``), with the stubs for
        ``crossings``, ``reset_event`` and ``hit`` where the flag is false (the loops then
        never call them). With ``method`` ("ros34pw2" or "dopri5") the derivative form
        that loop does not call (``rhs_into``, resp. ``rhs``) is a stub too, so a run
        compiles one of the two (0.4-0.7 s each on the RA diagrams; the Dormand-Prince
        driver takes its initial step through ``rhs_into`` too). A function that does not
        compile raises numba's error."""
        key = (crossings, reset, hit, method)
        found = self._addresses.get(key)
        if found is None:
            from numba.experimental.function_type import _get_jit_address

            from rastflow.codegen import segments

            wanted = {segments.CROSSINGS: crossings, segments.RESET: reset,
                      segments.HIT: hit, segments.RHS: method != "dopri5",
                      segments.RHS_INTO: method != "ros34pw2"}
            fa = np.empty(len(_LOOP_FUNCTIONS), dtype=np.int64)
            for i, name in enumerate(_LOOP_FUNCTIONS):
                fn = getattr(self.module, name) if wanted.get(i, True) else segments.STUBS[i]
                fa[i] = _get_jit_address(fn, segments.SIGNATURES[i])
                if fa[i] <= 0:          # numba gives 0 for what is not a compiled function
                    raise RastflowError(f"numba gave no compiled `{name}` for the "
                                        f"variable-step loops (structure "
                                        f"{self.code.key[:12]})")
            found = self._addresses[key] = fa
        return found

    def params(self, env) -> np.ndarray:
        return pack_params(env, self.code.layout)

    def held(self, env) -> np.ndarray:
        return pack_held(env, self.code.layout)

    @classmethod
    def for_model(cls, model: CompiledModel) -> JitModel:
        code = generate(model, "numba")
        if not code.jittable:
            raise RastflowError(f"the numba backend cannot compile `{model.name}`: "
                                f"{'; '.join(code.reasons)}; use backend: python")
        return _load(code)


_LOADED: dict[str, JitModel] = {}


def machine_code_cached(model: CompiledModel, names: tuple[str, ...] = ("outputs",)) -> bool:
    """Whether a numba run of ``model`` would find its functions ``names`` compiled: in this
    process, or in numba's cache for the current source (by default ``outputs``, which every
    run calls: its log; ``batch_run`` for the compiled batch loop). True
    where nothing would compile (a model numba cannot take) and where it cannot tell
    (numba's cache internals differ): a caller then does what it did before."""
    code = generate(model, "numba")
    if not code.jittable:
        return True
    try:
        jm = _load(code)
        for name in names:
            fn = getattr(jm.module, name)
            if not fn.signatures and not fn._cache._cache_file._load_index():
                return False
    except Exception:  # noqa: BLE001 - numba's cache internals, see the docstring
        return True
    return True


def _load(code: GeneratedCode) -> JitModel:
    cached = _LOADED.get(code.key)
    if cached is not None:
        return cached
    try:
        import numba
    except ImportError:
        raise RastflowError("backend `numba` needs numba: pip install 'rastflow[fast]'") \
            from None
    _start_clock()
    t0 = time.perf_counter()
    # named by the model's structure and the loops' text, so two rastflow versions (or
    # checkouts) sharing a cache folder do not rewrite each other's module
    import hashlib

    loops_hash = hashlib.sha256(BATCH.encode()).hexdigest()
    name = f"rastflow_gen_{hashlib.sha256((code.key + loops_hash).encode()).hexdigest()[:24]}"
    path = os.path.join(cache_dir(), name + ".py")
    source = code.source + BATCH
    if not os.path.exists(path) or _read(path) != source:
        tmp = f"{path}.{os.getpid()}.tmp"
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(_PRELUDE + source)
        os.replace(tmp, path)
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    memo: dict = {}
    for gname, mod, qualname in code.kernels:
        from rastflow.codegen.generate import _resolve

        setattr(module, gname, _jitify(_resolve(mod, qualname), memo, numba))
    spec.loader.exec_module(module)
    sys.modules[name] = module
    from rastflow.codegen.cached import njit
    from rastflow.codegen.inner import inner

    for fname in _SERIAL:
        # rhs_s (the scalar right-hand side) is called by the other functions only
        jit = inner if fname == "rhs_s" else njit
        setattr(module, fname, jit(getattr(module, fname)))
    for fname in _PARALLEL:
        setattr(module, fname, njit(parallel=True)(getattr(module, fname)))
    jm = JitModel(code, module, time.perf_counter() - t0)
    _LOADED[code.key] = jm
    return jm


def _read(path: str) -> str:
    with open(path, encoding="utf-8") as fh:
        text = fh.read()
    return text.removeprefix(_PRELUDE)


class _CompileClock:
    """Seconds numba spent compiling in this process, split into the model's functions and
    the loops of :mod:`rastflow.codegen.segments` (compiled once per installation); a
    compile nested in another counts towards the outer one. Loading machine code from the
    cache is not compiling and is not counted."""

    def __init__(self) -> None:
        self.seconds = {"model": 0.0, "loops": 0.0}
        self._depth = 0
        self._start = 0.0
        self._part = "model"

    def on_start(self, event) -> None:
        if self._depth <= 0:
            self._depth = 0
            self._start = time.perf_counter()
            dispatcher = event.data.get("dispatcher")
            module = getattr(getattr(dispatcher, "py_func", None), "__module__", "")
            self._part = "loops" if module == "rastflow.codegen.segments" else "model"
            notify_compiling(self._part)
        self._depth += 1

    def on_end(self, event) -> None:
        if self._depth <= 0:     # the clock started during this compile: not counted
            return
        self._depth -= 1
        # a failed compile (a block numba cannot type, tried again in every process) is not
        # machine code cached for the next run; it carries the exception (read directly:
        # numba 0.68's Event.is_failed answers the opposite)
        if self._depth == 0 and getattr(event, "_exc_details", None) is None:
            self.seconds[self._part] += time.perf_counter() - self._start


_CLOCK: _CompileClock | None = None


def compile_seconds() -> dict[str, float]:
    """What numba has compiled for this process so far, in seconds: ``{"model": ...,
    "loops": ...}`` (zeros before the numba backend was first used), and ``"aside"``, the
    part of ``"loops"`` compiled in a second process beside this one's compile of the
    model (:mod:`rastflow.codegen.aside`), when there was one."""
    return dict(_CLOCK.seconds) if _CLOCK is not None else {"model": 0.0, "loops": 0.0}


#: callables told ``part`` ("model" or "loops") as numba starts compiling one (see
#: :func:`on_compiling`)
_WATCHERS: list = []


def on_compiling(callback) -> Callable[[], None]:
    """Call ``callback(part)`` each time numba starts compiling for this process: ``part``
    is "model" (a diagram's functions) or "loops" (the solver loops, also when this process
    waits for them compiling in a second process, :mod:`rastflow.codegen.aside`); a sweep
    adds "workers" (its pool's processes compile the diagram's functions). A
    command uses it to say why the first run of a diagram is slow; returns the function
    that removes the callback. Imports nothing: a run that never uses numba never calls
    it."""
    _WATCHERS.append(callback)

    def remove() -> None:
        if callback in _WATCHERS:
            _WATCHERS.remove(callback)

    return remove


def notify_compiling(part: str) -> None:
    """Tell the :func:`on_compiling` callbacks that ``part`` starts compiling."""
    for callback in list(_WATCHERS):
        callback(part)


def note_compiled_aside(seconds: float) -> None:
    """Count a loop compiled for this process in a second process (see
    :func:`compile_seconds`)."""
    if seconds > 0.0:
        _start_clock()
        _CLOCK.seconds["loops"] += seconds
        _CLOCK.seconds["aside"] = _CLOCK.seconds.get("aside", 0.0) + seconds


_CLOCK_LOCK = threading.Lock()


def _start_clock() -> None:
    global _CLOCK
    with _CLOCK_LOCK:
        if _CLOCK is not None:
            return
        from numba.core import event

        class Listener(event.Listener):
            def on_start(self, ev):
                clock.on_start(ev)

            def on_end(self, ev):
                clock.on_end(ev)

        clock = _CompileClock()
        event.register("numba:compile", Listener())
        _CLOCK = clock
