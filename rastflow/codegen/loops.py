"""Numba source of the one stepping loop compiled with each model's code (see
:mod:`rastflow.codegen.jit`): ``batch_run``, RK4 or Euler over many parameter variants in
parallel (``prange``), for :func:`rastflow.engine.batch.simulate_batch`.

Why it is text and not a module like :mod:`rastflow.codegen.segments`: it calls the model's
fused fixed-step code (``rk4_steps``, ``euler_steps``: the whole step unrolled over the
model's states, generated per diagram) once per log tick, which numba inlines into the
parallel loop; the loop is a dozen lines, appended to the generated module and compiled
with it.
"""

BATCH = '''

def batch_run(X, dt_ns, steps_per_tick, n_ticks, P, D, out, cols, n_signals, method):
    """Whole runs of every variant (row of X), parallel over variants: each thread takes
    variants and integrates them from 0 to the last log tick, logging the selected output
    columns at every tick. method 0 = RK4, 1 = Euler. Returns the final states."""
    for b in prange(X.shape[0]):
        x = X[b].copy()
        y = np.empty(n_signals)
        t_ns = 0
        outputs(0.0, x, P[b], D[b], y)
        for j in range(cols.shape[0]):
            out[b, 0, j] = y[cols[j]]
        for k in range(1, n_ticks):
            if method == 0:
                x = rk4_steps(x, t_ns, dt_ns, steps_per_tick, P[b], D[b])
            else:
                x = euler_steps(x, t_ns, dt_ns, steps_per_tick, P[b], D[b])
            t_ns += steps_per_tick * dt_ns
            outputs(t_ns / 1e9, x, P[b], D[b], y)
            for j in range(cols.shape[0]):
                out[b, k, j] = y[cols[j]]
        X[b] = x
    return X
'''
