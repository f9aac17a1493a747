"""rastflow.codegen.cached: numba's cache loaded without numba's context refresh (the
compiler's registries, numpy's linear algebra and scipy.linalg among them)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import pytest

import rastflow
from rastflow.codegen.jit import numba_available

pytestmark = pytest.mark.skipif(not numba_available(), reason="numba not installed")

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BALL = os.path.join(ROOT, "diagrams", "examples", "bouncing_ball.yaml")

MODULE = '''
import numpy as np
from rastflow.codegen.cached import njit


@njit
def weighted(a, b):
    out = np.empty(a.shape[0])
    for i in range(a.shape[0]):
        out[i] = a[i] * b[i] + 1.0
    return out
'''

CHILD = '''
import json, sys
import numba
import numpy as np
sys.path.insert(0, sys.argv[1])
import quick_mod

A = np.array([[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]])
x = quick_mod.weighted(A[0], A[1])
out = {"x": x.tolist(), "hits": sum(quick_mod.weighted.stats.cache_hits.values()),
       "linalg_loaded": "numba.np.linalg" in sys.modules,
       "hash_secret": "numba.cpython.hashing" in sys.modules}
# a function no cache holds still compiles, with the registries the load skipped
inv = numba.njit(lambda M: np.linalg.inv(M))
out["inv_ok"] = bool(np.allclose(inv(A) @ A, np.eye(3)))
print(json.dumps(out))
'''


def _child(folder, env):
    proc = subprocess.run([sys.executable, "-c", CHILD, str(folder)], capture_output=True,
                          text=True, timeout=300, check=True, env=env, cwd=ROOT)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_a_cached_function_loads_without_the_compilers_registries(tmp_path):
    (tmp_path / "quick_mod.py").write_text(textwrap.dedent(MODULE))
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "nb"))
    first = _child(tmp_path, env)             # compiles (and caches) weighted
    second = _child(tmp_path, env)            # loads it
    assert first["hits"] == 0 and second["hits"] == 1
    assert first["linalg_loaded"]             # the compile refreshed the context
    assert not second["linalg_loaded"]        # the load did not (0.35-0.45 s of a run)
    assert second["hash_secret"]              # but what loaded code may link against
    assert second["x"] == first["x"] == [5.0, 4.0, 1.1]
    assert first["inv_ok"] and second["inv_ok"]


def test_every_function_rastflow_caches_loads_quickly():
    from numba.core.dispatcher import Dispatcher

    from rastflow.codegen import segments
    from rastflow.codegen.cached import QuickLoadCache
    from rastflow.engine.evaluator import Evaluator

    loops = [v for v in vars(segments).values() if isinstance(v, Dispatcher)]
    ev = Evaluator(rastflow.load(BALL), 0, "numba")
    module = ev.jit.module
    model = [v for v in vars(module).values() if isinstance(v, Dispatcher)]
    assert len(loops) > 25 and {"rhs", "rhs_s", "outputs"} <= {
        f.py_func.__name__ for f in model}
    for fn in loops + model:
        assert isinstance(fn._cache, QuickLoadCache), fn.py_func.__qualname__
