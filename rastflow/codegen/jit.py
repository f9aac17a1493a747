"""The numba backend: generated model code and stepping loops compiled with ``numba.njit``.

:class:`JitModel` writes the numba dialect of the generated code (``rhs``, ``outputs``) and
the stepping loops (fixed-step RK4 and an adaptive Dormand-Prince 5(4) segment) into one
module file in the cache folder, named by the diagram's *structure* key, and compiles it
with ``njit(cache=True)``: a second run, or a run with other parameter values, loads the
machine code from disk instead of compiling. Block kernels are plain Python functions; they
(and the helpers they call, e.g. :mod:`rastflow.numerics`) are compiled as copies with their
globals swapped for compiled versions, so no block is written twice.

The loops run between major times (sample hits, breakpoints, t_end): the variable-step ones
take the log ticks in between from their continuous extension (outputs computed in compiled
code into a buffer the engine flushes) and watch the event functions after every step,
locating a crossing and applying its reset (the generated ``reset_event``) themselves, so
neither logging nor events make them stop. Their ``*_hits`` variants also run the sample
hits themselves (the generated ``hit``) where every discrete kernel compiles (noise draws
read from each block's buffered stream). Otherwise discrete blocks and major-time logging
stay in Python, so a block numba cannot compile (one wrapping filterpy, say) runs in
Python at its sample hits while the continuous plant stays compiled.
"""

from __future__ import annotations

import importlib.util
import os
import sys
import time
import types
from dataclasses import dataclass
from typing import Any

import numpy as np

from rastflow.codegen.generate import GeneratedCode, Layout, generate, pack_held, pack_params
from rastflow.codegen.loops import LOOPS
from rastflow.errors import RastflowError
from rastflow.model.compiled import CompiledModel

_PRELUDE = "import numpy as np\nfrom numba import prange\n\n"
_SERIAL = ("rhs_s", "rhs", "rhs_into", "outputs", "crossings", "rk4_steps", "euler_steps",
           "watch_events", "count_ticks", "log_row", "dopri5_segment", "fd_jacobian",
           "contraction", "jumped", "hit", "do_hit", "rosenbrock_segment",
           "rosenbrock_segment_hits", "dopri5_segment_hits", "rosenbrock_segment_handoff",
           "rosenbrock_segment_hits_handoff", "dopri5_segment_handoff",
           "dopri5_segment_hits_handoff", "reset_event", "dense_at", "any_terminal",
           "g_on_step", "crosses", "find_crossing", "locate_events", "apply_located",
           "events_in_step", "noise_ready")
_PARALLEL = ("batch_run",)


def numba_available() -> bool:
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def cache_dir() -> str:
    """Where generated modules and numba's machine code live (``RASTFLOW_CACHE`` or
    ``~/.cache/rastflow``)."""
    from rastflow.cache import cache_root

    path = os.path.join(cache_root(), "generated")
    os.makedirs(path, exist_ok=True)
    return path


def _jitify(fn, memo: dict, numba):
    """A numba-compiled copy of ``fn`` whose global plain-Python functions are compiled
    copies too (recursively); modules, constants and numba dispatchers pass through."""
    if fn in memo:
        return memo[fn]
    if hasattr(fn, "py_func"):  # already a dispatcher
        memo[fn] = fn
        return fn
    globs = dict(fn.__globals__)
    for name in fn.__code__.co_names:
        obj = globs.get(name)
        if isinstance(obj, types.FunctionType) and obj is not fn:
            globs[name] = _jitify(obj, memo, numba)
    copy = types.FunctionType(fn.__code__, globs, fn.__name__, fn.__defaults__,
                              fn.__closure__)
    # a kernel of a block file beside a diagram is compiled under a name of its own (see
    # rastflow._user), which numba's cache cannot locate: compiled afresh per process
    compiled = numba.njit(cache=os.path.isfile(fn.__code__.co_filename))(copy)
    memo[fn] = compiled
    globs[fn.__name__] = compiled
    return compiled


@dataclass
class JitModel:
    """Compiled ``rhs``/``outputs`` and loops of one diagram structure."""

    code: GeneratedCode
    module: Any
    compile_s: float

    @property
    def layout(self) -> Layout:
        return self.code.layout

    def __getattr__(self, name: str):
        if name in _SERIAL + _PARALLEL:
            return getattr(self.module, name)
        raise AttributeError(name)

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


def _load(code: GeneratedCode) -> JitModel:
    cached = _LOADED.get(code.key)
    if cached is not None:
        return cached
    try:
        import numba
    except ImportError:
        raise RastflowError("backend `numba` needs numba: pip install 'rastflow[fast]'") \
            from None
    t0 = time.perf_counter()
    # named by the model's structure and the loops' text, so two rastflow versions (or
    # checkouts) sharing a cache folder do not rewrite each other's module
    import hashlib

    loops_hash = hashlib.sha256(LOOPS.encode()).hexdigest()
    name = f"rastflow_gen_{hashlib.sha256((code.key + loops_hash).encode()).hexdigest()[:24]}"
    path = os.path.join(cache_dir(), name + ".py")
    source = code.source + LOOPS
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
    for fname in _SERIAL:
        setattr(module, fname, numba.njit(cache=True)(getattr(module, fname)))
    for fname in _PARALLEL:
        setattr(module, fname, numba.njit(cache=True, parallel=True)(getattr(module, fname)))
    jm = JitModel(code, module, time.perf_counter() - t0)
    _LOADED[code.key] = jm
    return jm


def _read(path: str) -> str:
    with open(path, encoding="utf-8") as fh:
        text = fh.read()
    return text.removeprefix(_PRELUDE)
