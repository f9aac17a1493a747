"""numba's on-disk cache, loaded without first loading numba's whole compiler.

Before it loads a function from its cache, numba refreshes its target context: it imports
every module that registers a lowering (numba's list, numpy's linear algebra among them,
which imports ``scipy.linalg`` to check for BLAS) and installs their registries. That is
what a *compile* needs. Loading machine code from the cache needs the symbols it links
against: numba's runtime (NRT, which compiled code calls to allocate arrays; initialised
here), the hash secret of ``numba.cpython.hashing`` (imported here, 0.04 s), the C helpers
and math functions numba installs when it starts, the threading layer of a ``parallel``
function (numba's own ``reload_init`` of the cached result) and what third-party numba
extensions add (initialised here, as numba's dispatcher does). On the README main job
with a warm cache the refresh was 0.35-0.45 s of a 1.8-2.5 s run (2-core development VM,
load about 0.9; A/B, the signals of both runs bit-identical).

:func:`njit` is ``numba.njit(cache=True)`` whose cache loads without the refresh
(:class:`QuickLoadCache`). A function the cache does not hold is compiled as before, and
numba's compiler refreshes the context itself (``CompilerBase.__init__``), so nothing
that compiles goes without its registries.
"""

from __future__ import annotations

import numba
from numba.core.caching import FunctionCache


class QuickLoadCache(FunctionCache):
    """numba's function cache, minus the target context's refresh before a load (what
    the loaded code links against is set up, see the module docstring)."""

    def load_overload(self, sig, target_context):
        if not (hasattr(self, "_load_overload")
                and hasattr(self, "_guard_against_spurious_io_errors")):
            return super().load_overload(sig, target_context)    # a numba that differs
        import numba.cpython.hashing  # noqa: F401 - defines the hash secret's symbols
        from numba.core import entrypoints
        from numba.core.runtime import rtsys

        entrypoints.init_all()
        rtsys.initialize(target_context)
        with self._guard_against_spurious_io_errors():
            return self._load_overload(sig, target_context)


def quick_load(dispatcher):
    """Give ``dispatcher`` (a numba ``Dispatcher``) a :class:`QuickLoadCache`; returns
    it. Anything else (a plain function under ``NUMBA_DISABLE_JIT``) is returned as it
    is."""
    if hasattr(dispatcher, "_cache") and hasattr(dispatcher, "py_func"):
        dispatcher._cache = QuickLoadCache(dispatcher.py_func)
    return dispatcher


def njit(fn=None, **options):
    """``numba.njit(cache=True, **options)`` with a :class:`QuickLoadCache`, as a
    decorator (bare or with options) or a call."""
    def wrap(f):
        return quick_load(numba.njit(cache=True, **options)(f))
    return wrap if fn is None else wrap(fn)
