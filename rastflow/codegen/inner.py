"""Numba functions compiled to be called from other compiled code only.

With every function numba compiles two wrappers through which Python and C call it. A
function that only other compiled code calls (a block kernel, a helper of the
variable-step loops, the generated ``rhs_s``) never uses them, and building, optimising
and caching them was about a third of a model's first compile (the README main job's
functions: 12.5 s against 8.1 s without them) and 1.6 s of the Rosenbrock loop's (2-core
development VM; A/B with empty caches). :func:`inner` compiles without them.

Called from Python, such a function would jump to an address that does not exist, so its
dispatcher refuses Python calls with a ``TypeError``; :func:`python_callable` gives a twin
compiled with the wrappers (for tests). Its machine code is cached under a name of its own
(the qualified name with ``__inner``): numba's cache index does not record whether the
wrappers were compiled, so a dispatcher with wrappers must never load it.
"""

from __future__ import annotations

import numba
from numba.core.registry import CPUDispatcher

#: what numba compiles for an inner function (nopython, as ``njit``)
_OPTIONS = {"nopython": True, "no_cpython_wrapper": True, "no_cfunc_wrapper": True}
_SUFFIX = "__inner"


class InnerDispatcher(CPUDispatcher):
    """A dispatcher whose functions have no Python entry point: calls from compiled code
    only. Its cache loads without numba's context refresh (:mod:`rastflow.codegen.cached`)."""

    def enable_caching(self):
        from rastflow.codegen.cached import QuickLoadCache

        self._cache = QuickLoadCache(self.py_func)

    def __call__(self, *args, **kwargs):
        raise TypeError(f"`{self.py_func.__name__}` is compiled to be called from compiled "
                        f"code only; use rastflow.codegen.inner.python_callable(...) to call "
                        f"it from Python")


def inner(fn, *, cache: bool = True):
    """``njit`` without the wrappers (see the module docstring), as a decorator or a call.
    It renames the function it is given (``__qualname__`` gains ``__inner``, for the
    cache; give it a copy to keep the original's name). With ``NUMBA_DISABLE_JIT`` the
    plain function."""
    if numba.config.DISABLE_JIT:
        return fn
    if not fn.__qualname__.endswith(_SUFFIX):
        fn.__qualname__ += _SUFFIX
    dispatcher = InnerDispatcher(py_func=fn, locals={}, targetoptions=dict(_OPTIONS))
    if cache:
        dispatcher.enable_caching()
    return dispatcher


_CALLABLE: dict = {}


def python_callable(fn):
    """A twin of the inner function ``fn`` that Python can call: the same source, compiled
    with the wrappers and not cached (for tests); anything else is returned as it is."""
    if not isinstance(fn, InnerDispatcher):
        return fn
    twin = _CALLABLE.get(fn)
    if twin is None:
        twin = _CALLABLE[fn] = numba.njit(fn.py_func)
    return twin
