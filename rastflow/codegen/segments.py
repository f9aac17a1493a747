"""The variable-step loops of the numba backend, compiled once per installation.

Dormand-Prince 5(4) (:func:`dopri5_segment`) and Rosenbrock-W ROS34PW2
(:func:`rosenbrock_segment`) run from a time towards a stop without returning to Python:
they log from their continuous extensions, watch the event functions after every step,
locate a crossing and apply its reset, and run sample hits (noisy ones from buffered
streams). They do not depend on the diagram: they call the model's functions at the
addresses in ``fa``, so numba compiles this module once and keeps the machine code in its
cache, and a new diagram compiles only its own functions
(:meth:`rastflow.codegen.jit.JitModel.addresses`). The address is a run-time value, which
keeps the loops cacheable (numba refuses to cache code holding a constant address).

``fa`` holds, at the indices below, the addresses of the model's ``rhs(t, x, p, d) -> dx``,
``rhs_into(t, x, p, d, out)``, ``outputs(t, x, p, d, y)``, ``crossings(t, x, p, d, g)``,
``reset_event(k, t, x, p, d) -> x`` and ``hit(t, x, p, d, mask, y)``, each compiled for
:data:`SIGNATURES` (every array float64 and C-contiguous, ``mask`` boolean). A model
without events or compiled hits passes the stubs :func:`no_crossings`, :func:`no_reset`,
:func:`no_hit`, which the loops then never call (no event function, ``ev_inside`` false, no
rate); the Rosenbrock loop calls only ``rhs`` and the Dormand-Prince loop only ``rhs_into``,
so the other is the stub :func:`no_rhs_into` or :func:`no_rhs` (NaN if called).

A call through an address is an indirect call in numba's own calling convention (an
exception raised in the callee propagates as from a direct call): a few ns more than a
direct one (9-12 ns a call through the address against 6 ns a direct call, on a two-state
RK4 loop), where a step of these loops costs microseconds. The fixed-step loops
(``rk4_steps``, ``euler_steps``, ``batch_run``) stay in the generated module, fused with the
model's code, where that matters.

The loops' helpers are :func:`rastflow.codegen.inner.inner` functions (no Python entry
point, a shorter first compile); call one from Python through
:func:`rastflow.codegen.inner.python_callable`. The loops and the stubs keep theirs.
"""

import numpy as np
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from rastflow.codegen.cached import njit
from rastflow.codegen.inner import inner

#: the indices of ``fa``
RHS, RHS_INTO, OUTPUTS, CROSSINGS, RESET, HIT = range(6)

_V = types.float64[::1]
_INTO = types.void(types.float64, _V, _V, _V, _V)
#: what each function of ``fa`` is compiled for, in its order
SIGNATURES = (types.float64[::1](types.float64, _V, _V, _V), _INTO, _INTO, _INTO,
              types.float64[::1](types.int64, types.float64, _V, _V, _V),
              types.void(types.float64, _V, _V, _V, types.boolean[::1], _V))


def _accepts(formal, given) -> bool:
    """Whether an argument typed ``given`` may go where ``target`` has ``formal``: arrays
    exactly (numba's array conversion would reinterpret a strided, read-only or integer
    array as the contiguous float64 one), numbers where they convert without loss of kind
    (an int where a float is expected, an int where an int is)."""
    if isinstance(formal, types.Array):
        return given == formal
    if isinstance(formal, types.Integer):
        return isinstance(given, types.Integer)
    return isinstance(given, (types.Integer, types.Float))


def _call(target, given):
    """The typing result of an intrinsic calling, at an int64 address, a function compiled
    for the signature ``target`` with arguments typed ``given`` (the address first); None
    (a typing error) where an argument is not what ``target`` takes."""
    if not isinstance(given[0], types.Integer) or len(given) != len(target.args) + 1 or \
            not all(_accepts(f, g) for f, g in zip(target.args, given[1:], strict=True)):
        return None

    def codegen(context, builder, sig, args):
        fnty = context.call_conv.get_function_type(target.return_type, target.args)
        fn = builder.inttoptr(args[0], fnty.as_pointer())
        status, res = context.call_conv.call_function(builder, fn, target.return_type,
                                                      target.args, args[1:])
        with cgutils.if_unlikely(builder, status.is_error):
            context.call_conv.return_status_propagate(builder, status)
        return res
    return target.return_type(types.int64, *target.args), codegen


@intrinsic
def call_rhs(typingctx, addr, t, x, p, d):
    """``rhs(t, x, p, d)`` at ``addr``."""
    return _call(SIGNATURES[RHS], (addr, t, x, p, d))


@intrinsic
def call_into(typingctx, addr, t, x, p, d, out):
    """``rhs_into``, ``outputs`` or ``crossings`` ``(t, x, p, d, out)`` at ``addr``."""
    return _call(_INTO, (addr, t, x, p, d, out))


@intrinsic
def call_reset(typingctx, addr, k, t, x, p, d):
    """``reset_event(k, t, x, p, d)`` at ``addr``."""
    return _call(SIGNATURES[RESET], (addr, k, t, x, p, d))


@intrinsic
def call_hit(typingctx, addr, t, x, p, d, mask, y):
    """``hit(t, x, p, d, mask, y)`` at ``addr``."""
    return _call(SIGNATURES[HIT], (addr, t, x, p, d, mask, y))


@njit
def no_crossings(t, x, p, d, g):
    """The stub ``crossings`` of a model without event functions (never called)."""
    return None


@njit
def no_reset(k, t, x, p, d):
    """The stub ``reset_event`` where the resets do not compile (``ev_inside`` false)."""
    return x.copy()


@njit
def no_hit(t, x, p, d, mask, y):
    """The stub ``hit`` where the hits do not compile or there are none (no rate)."""
    return None


@njit
def no_rhs(t, x, p, d):
    """The stub ``rhs`` of a Dormand-Prince run (that loop calls ``rhs_into``): NaN, so a
    call by mistake would end the run as non-finite, never pass for a derivative."""
    return np.full(x.shape[0], np.nan)


@njit
def no_rhs_into(t, x, p, d, out):
    """The stub ``rhs_into`` of a Rosenbrock run (that loop calls ``rhs``): NaN, as
    :func:`no_rhs`."""
    for i in range(out.shape[0]):
        out[i] = np.nan


#: the stubs by index of ``fa``
STUBS = {RHS: no_rhs, RHS_INTO: no_rhs_into, CROSSINGS: no_crossings, RESET: no_reset,
         HIT: no_hit}


# The loops copy arrays with this, not with slice assignment (``a[:] = b``): numba
# compiles, for every slice assignment from an array, the formatting of its shape-mismatch
# message (f-strings, ``str`` of integers, ``join``), which was 4.8 s of the Rosenbrock
# loop's 24.5 s first compile here. The copies are the same element by element.
@inner
def put(dst, src):
    """``dst[:] = src`` for 1-D arrays of one length."""
    if dst.shape[0] != src.shape[0]:
        raise ValueError("put: the lengths differ")
    for i in range(src.shape[0]):
        dst[i] = src[i]


@inner
def dense_coefficients(tdense, u, C):
    """``C = tdense @ u``, summed in index order: the Rosenbrock step's continuous
    extension from its stages. A loop rather than ``@``, whose BLAS call numba compiled
    for 0.6 s, in an order BLAS does not promise (its kernels depend on the processor)."""
    for m in range(tdense.shape[0]):
        for i in range(u.shape[1]):
            acc = 0.0
            for s in range(u.shape[0]):
                acc += tdense[m, s] * u[s, i]
            C[m, i] = acc


@inner
def fd_jacobian(fa, t, x, f0, p, d, color, n_colors, pattern, x_typ, J):
    """Forward-difference Jacobian into J, one f call per column group (colour); increments
    sqrt(eps) max(|x_j|, x_typ_j), made exactly representable."""
    n = x.shape[0]
    dx = np.empty(n)
    for j in range(n):
        dx[j] = 1.4901161193847656e-08 * max(abs(x[j]), x_typ[j])
        dx[j] = (x[j] + dx[j]) - x[j]
    for c in range(n_colors):
        xp = x.copy()
        for j in range(n):
            if color[j] == c:
                xp[j] = x[j] + dx[j]
        fp = call_rhs(fa[RHS], t, xp, p, d)
        for j in range(n):
            if color[j] == c:
                for i in range(n):
                    J[i, j] = (fp[i] - f0[i]) / dx[j] if pattern[i, j] else 0.0
    return n_colors


@inner
def watch_events(fa, t, x, p, d, g, g_new, dirs):
    """Event functions at (t, x) into g_new; True if one crossed in its declared direction
    since g (a function leaving exactly 0 counts: the Python driver's search decides)."""
    if g.shape[0] == 0:
        return False
    call_into(fa[CROSSINGS], t, x, p, d, g_new)
    for i in range(g.shape[0]):
        a = g[i]
        b = g_new[i]
        rising = a <= 0.0 and b >= 0.0 and (a < 0.0 or b > 0.0)
        falling = a >= 0.0 and b <= 0.0 and (a > 0.0 or b < 0.0)
        if (rising and dirs[i] >= 0) or (falling and dirs[i] <= 0):
            return True
    return False


@inner
def count_ticks(next_ns, period_ns, stop_ns, t_new):
    """Log ticks from next_ns on that an accepted step ending at t_new covers (those at or
    after stop_ns are the major time's)."""
    k = 0
    if period_ns <= 0:
        return 0
    q = next_ns
    while q < stop_ns and q / 1e9 <= t_new:
        k += 1
        q += period_ns
    return k


@inner
def log_row(fa, tq, xq, p, d, y, cols, ybuf, row):
    call_into(fa[OUTPUTS], tq, xq, p, d, y)
    for j in range(cols.shape[0]):
        ybuf[row, j] = y[cols[j]]


@inner
def lu_factor(A, piv):
    """LU factorization with partial pivoting in place, A = P L U (L unit lower, both in
    A; row k swapped with row ``piv[k]`` at step k), as LAPACK's unblocked getf2 and so
    scipy.linalg.lu_factor compute it. numba offers no factor/solve pair (np.linalg.solve
    factors again on every call; np.linalg.inv and four products cost 9.9 us against 5.6
    us for this and four :func:`lu_solve` at n = 23, the RA diagrams' size, on the
    2-core development VM), and a W-method solves four stages with one factorization. A
    zero pivot leaves its column as it is (the solves then give inf/nan, which the step
    rejects)."""
    n = A.shape[0]
    for k in range(n):
        p = k
        big = abs(A[k, k])
        for i in range(k + 1, n):
            if abs(A[i, k]) > big:
                big = abs(A[i, k])
                p = i
        piv[k] = p
        if p != k:
            for j in range(n):
                a = A[k, j]
                A[k, j] = A[p, j]
                A[p, j] = a
        if A[k, k] != 0.0:
            inv = 1.0 / A[k, k]
            for i in range(k + 1, n):
                A[i, k] *= inv
                m = A[i, k]
                if m != 0.0:
                    for j in range(k + 1, n):
                        A[i, j] -= m * A[k, j]


@inner
def lu_solve(LU, piv, b):
    """x with A x = b from :func:`lu_factor`'s LU and piv (scipy.linalg.lu_solve's
    result): the row swaps, then forward and back substitution."""
    x = b.copy()
    lu_solve_in_place(LU, piv, x)
    return x


@inner
def lu_solve_in_place(LU, piv, x):
    """:func:`lu_solve` overwriting ``x`` (holding b) with the solution."""
    n = LU.shape[0]
    for k in range(n):
        p = piv[k]
        if p != k:
            a = x[k]
            x[k] = x[p]
            x[p] = a
    for i in range(n):
        acc = x[i]
        for j in range(i):
            acc -= LU[i, j] * x[j]
        x[i] = acc
    for i in range(n - 1, -1, -1):
        acc = x[i]
        for j in range(i + 1, n):
            acc -= LU[i, j] * x[j]
        x[i] = acc / LU[i, i]


@inner
def contraction(df, dx, W, piv, J, weight):
    """max|M^-1 (df - J dx)| weight / max|dx| weight, M = I/(h gamma) - J as factored in
    ``W``/``piv``: how well J predicted the change df of f along dx, as the contraction
    rate a simplified Newton iteration with J would have."""
    n = dx.shape[0]
    denom = 0.0
    for i in range(n):
        denom = max(denom, abs(dx[i]) * weight[i])
    if not denom > 0.0:
        return 0.0
    q = np.empty(n)
    for i in range(n):                  # df - J dx, summed in index order (no BLAS call)
        acc = 0.0
        for j in range(n):
            acc += J[i, j] * dx[j]
        q[i] = df[i] - acc
    lu_solve_in_place(W, piv, q)
    num = 0.0
    for i in range(n):
        num = max(num, abs(q[i]) * weight[i])
    return num / denom


@inner
def jumped(g, g_new, dirs):
    """Whether a jump at a major time (a sample hit) moved an event function across zero in
    its direction: the rule of the Python driver's ``fired(..., located=False)``."""
    for i in range(g.shape[0]):
        a = g[i]
        b = g_new[i]
        if (a <= 0.0 and b > 0.0 and dirs[i] >= 0) or (a >= 0.0 and b < 0.0 and dirs[i] <= 0):
            return True
    return False


@inner
def dense_at(kind, M, x, t, hh, tq, xq):
    """The accepted step's continuous extension at tq into xq: kind 0 is the Rosenbrock
    form (x + th Horner(M), M = tdense @ stages), kind 1 Dormand-Prince's (Hairer's four
    rows r1..r4 in M)."""
    th = (tq - t) / hh
    n = x.shape[0]
    if kind == 0:
        last = M.shape[0] - 1
        for i in range(n):
            acc_i = M[last, i]
            for m in range(last - 1, -1, -1):
                acc_i = M[m, i] + th * acc_i
            xq[i] = x[i] + th * acc_i
    else:
        s1 = 1.0 - th
        for i in range(n):
            xq[i] = x[i] + th * (M[0, i] + s1 * (M[1, i] + th * (M[2, i] + s1 * M[3, i])))


@inner
def g_on_step(fa, kind, M, x, t, hh, tq, xq, p, d, gt, k):
    dense_at(kind, M, x, t, hh, tq, xq)
    call_into(fa[CROSSINGS], tq, xq, p, d, gt)
    return gt[k]


@inner
def crosses(ga, gb, direction):
    if direction > 0:
        return ga < 0.0 and 0.0 <= gb
    if direction < 0:
        return ga > 0.0 and 0.0 >= gb
    return (ga < 0.0 and 0.0 <= gb) or (ga > 0.0 and 0.0 >= gb)


@inner
def find_crossing(fa, kind, M, x, t, t1, hh, p, d, gt, xq, k, direction, g1):
    """The first crossing of event function k in (t, t1] on the step's continuous
    extension, or nan: the compiled twin of ``solvers.events.find_event`` (four samples,
    a start exactly on the surface resolved by halving, Illinois to xtol). At t1 the
    function is ``g1``, its value at the step's end state, as the Python driver's dense
    output gives the end state exactly there (the extension is only within rounding)."""
    xtol = max(1e-12, 4.0 * 2.220446049250313e-16 * max(abs(t), abs(t1)))
    samples = 4
    step = (t1 - t) / samples
    grid = np.empty(samples + 1)
    for i in range(samples + 1):
        grid[i] = i * step + t
    grid[samples] = t1
    ta = t
    ga = g_on_step(fa, kind, M, x, t, hh, t, xq, p, d, gt, k)
    first = 1
    if ga == 0.0:
        tn = grid[1]
        found = False
        t_near = 0.0
        g_near = 0.0
        for _ in range(40):
            gn = g_on_step(fa, kind, M, x, t, hh, tn, xq, p, d, gt, k)
            if gn != 0.0:
                found = True
                t_near = tn
                g_near = gn
            tn = t + 0.5 * (tn - t)
            if tn - t <= xtol:
                break
        if found:
            ta = t_near
            ga = g_near
            first = samples + 1
            for i in range(1, samples + 1):
                if grid[i] > ta:
                    first = i
                    break
    for i in range(first, samples + 1):
        tb = grid[i]
        gb = g1 if i == samples else g_on_step(fa, kind, M, x, t, hh, tb, xq, p, d, gt, k)
        if crosses(ga, gb, direction):
            # Illinois on [ta, tb]
            side = 0
            if gb == 0.0:
                return tb
            for _ in range(100):
                width = tb - ta
                if width <= xtol:
                    break
                denom = gb - ga
                tm = tb - gb * width / denom if denom != 0.0 else 0.5 * (ta + tb)
                if not (ta < tm and tm < tb):
                    tm = 0.5 * (ta + tb)
                tm = min(max(tm, ta + 0.5 * xtol), tb - 0.5 * xtol)
                gm = g_on_step(fa, kind, M, x, t, hh, tm, xq, p, d, gt, k)
                if gm == 0.0:
                    return tm
                if gm * ga > 0.0:
                    ta = tm
                    ga = gm
                    if side == -1:
                        gb *= 0.5
                    side = -1
                else:
                    tb = tm
                    gb = gm
                    if side == 1:
                        ga *= 0.5
                    side = 1
            return tb
        ta = tb
        ga = gb
    return np.nan


@inner
def locate_events(fa, kind, M, x, t, t1, hh, p, d, g, g_new, dirs, gt, xq, which):
    """The earliest located crossing among the event functions that changed sign in the
    step (the Python driver's ``fired(..., located=True)`` and search): its time and how
    many functions cross there (their indices in ``which``); 0 if the search finds none."""
    t_hit = np.inf
    nw = 0
    for i in range(g.shape[0]):
        a = g[i]
        b = g_new[i]
        rising = a <= 0.0 and b >= 0.0 and (a < 0.0 or b > 0.0)
        falling = a >= 0.0 and b <= 0.0 and (a > 0.0 or b < 0.0)
        if not ((rising and dirs[i] >= 0) or (falling and dirs[i] <= 0)):
            continue
        tc = find_crossing(fa, kind, M, x, t, t1, hh, p, d, gt, xq, i, dirs[i], b)
        if tc != tc:
            continue
        if tc < t_hit:
            t_hit = tc
            which[0] = i
            nw = 1
        elif tc == t_hit:
            which[nw] = i
            nw += 1
    return t_hit, nw


@inner
def events_in_step(fa, kind, M, x, t, t_new, hh, p, d, g, g_new, dirs, gt, xq, which, next_ns,
                   period_ns, tgt_ns, k):
    """:func:`locate_events` in an accepted step: (the time the step now ends, the number of
    events there, the log ticks before it); (t_new, 0, k) when the search finds none."""
    t_hit, nw = locate_events(fa, kind, M, x, t, t_new, hh, p, d, g, g_new, dirs, gt, xq, which)
    if nw > 0:
        return t_hit, nw, count_ticks(next_ns, period_ns, tgt_ns, t_hit)
    return t_new, 0, k


@inner
def apply_located(fa, kind, M, x, t, hh, t_hit, nw, which, p, d, g, xq, ebuf_k, ebuf_t, evs,
                  t_new, x_new):
    """Roll the step back to t_hit (its end state itself when the event is at its end) and
    apply the resets of the events there, recorded in the event buffer; g becomes the
    functions after them. Returns the new state."""
    if t_hit == t_new:
        xe = x_new.copy()
    else:
        dense_at(kind, M, x, t, hh, t_hit, xq)
        xe = xq.copy()
    nx = xe.shape[0]
    nd = d.shape[0]
    if ebuf_t.shape[1] < 1 + 2 * (nx + nd):
        raise ValueError("apply_located: the event buffer's rows are too short")
    for w in range(nw):
        row = evs[0]
        # the time, then the state and held values before and after the reset
        ebuf_t[row, 0] = t_hit
        for i in range(nx):
            ebuf_t[row, 1 + i] = xe[i]
        for i in range(nd):
            ebuf_t[row, 1 + nx + i] = d[i]
        xe = call_reset(fa[RESET], which[w], t_hit, xe, p, d)
        if xe.shape[0] != nx:
            raise ValueError("apply_located: a reset changed the state's length")
        for i in range(nx):
            ebuf_t[row, 1 + nx + nd + i] = xe[i]
        for i in range(nd):
            ebuf_t[row, 1 + 2 * nx + nd + i] = d[i]
        ebuf_k[row] = which[w]
        evs[0] += 1
    call_into(fa[CROSSINGS], t_hit, xe, p, d, g)
    return xe


@inner
def any_terminal(which, nw, terms):
    """Whether one of the nw events just applied ends the run (status 10)."""
    for w in range(nw):
        if terms[which[w]]:
            return True
    return False


@inner
def noise_ready(rnext, tgt_ns, rate_blocks, nz_count, nz_cur, ahead):
    """Whether every noisy block with a hit at tgt_ns has a draw left in its buffer (else
    the loop returns, status 9, for the Python driver to draw the next ones)."""
    for r in range(rnext.shape[0]):
        if rnext[r] == tgt_ns:
            for b in range(rate_blocks.shape[1]):
                if rate_blocks[r, b] and nz_count[b] > 0 and nz_cur[b] >= ahead:
                    return False
    return True


@inner
def do_hit(fa, t, x, p, d, y, mask, rnext, rperiod, rate_blocks, tgt_ns, next_ns, period_ns,
           cols, ybuf, tbuf, row, nz_first, nz_count, nz_didx, nz_buf, nz_cur):
    """Run the sample hit at tgt_ns (the loop is there): the rates due, each noisy block's
    next draws from its stream's buffer into its noise slots, the generated ``hit``
    (discrete outputs, then updates, into d; every signal into y) and the log tick at the
    hit if there is one. Returns (row, next_ns)."""
    mask[:] = False
    for r in range(rnext.shape[0]):
        if rnext[r] == tgt_ns:
            for b in range(mask.shape[0]):
                if rate_blocks[r, b]:
                    mask[b] = True
            rnext[r] += rperiod[r]
    for b in range(mask.shape[0]):
        if mask[b] and nz_count[b] > 0:
            c = nz_cur[b]
            for i in range(nz_count[b]):
                j = nz_first[b] + i
                d[nz_didx[j]] = nz_buf[j, c]
            nz_cur[b] = c + 1
    call_hit(fa[HIT], t, x, p, d, mask, y)
    if period_ns > 0 and next_ns == tgt_ns:
        for j in range(cols.shape[0]):
            ybuf[row, j] = y[cols[j]]
        tbuf[row] = next_ns
        row += 1
        next_ns += period_ns
    return row, next_ns



@inner
def next_target(rnext, stop_ns):
    """Where the next step must land: the next sample hit before ``stop_ns``, else it."""
    tgt_ns = stop_ns
    for r in range(rnext.shape[0]):
        if rnext[r] < tgt_ns:
            tgt_ns = rnext[r]
    return tgt_ns


@inner
def crossed_at_hit(fa, t, x, p, d, g, g_new, dirs):
    """After a sample hit at (t, x): True if its jump moved an event function across zero
    in its direction (g then kept: the Python driver handles it, status 6); else the event
    functions now go into g."""
    if g.shape[0] == 0:
        return False
    call_into(fa[CROSSINGS], t, x, p, d, g_new)
    if jumped(g, g_new, dirs):
        return True
    put(g, g_new)
    return False


@njit
def rosenbrock_segment(fa, x, t, t_stop, h, rtol, atol, h_min, h_max, p, d, J, ft, W, piv, f0, cs,
                       color, n_colors, pattern, x_typ, ta, tc, tm, te, alpha_sum, gamma_sum,
                       gamma, tdense, max_steps, next_ns, period_ns, stop_ns, cols, y, ybuf,
                       tbuf, g, dirs, terms, rnext, rperiod, rate_blocks, mask, ev_inside,
                       ebuf_k, ebuf_t, evs, max_at_once, nz_first, nz_count, nz_didx,
                       nz_buf, nz_cur, nz_ahead):
    """Rosenbrock-W ROS34PW2 (order 3, embedded 2) from t towards t_stop: the compiled twin
    of ``solvers.implicit.Ros34PW2`` driven by ``AdaptiveIntegrator`` with the PI
    controller (alpha 0.7, beta 0.4, factors [0.2, 5], no growth right after a rejection,
    short landing steps kept out of the PI memory), with the same Jacobian policy: J is
    recomputed when the free contraction rate along the last stage exceeds 0.1, when every
    4th error-limited step's probe along the error estimate exceeds 1e-3, or when a step
    with a stale J is rejected and J measurably missed; so J (and the LU factors of
    I/(h gamma) - J, reused while h gamma is unchanged) survive sample hits.

    Carried state, updated in place: J, ft (df/dt with J), W and piv (those factors, see
    :func:`lu_factor`), f0 (f at (t, x) when
    cs[8]), cs = [err_prev, rejected, jac_fresh, refresh, jac_age, checks, have_J, w_key,
    f0_valid].

    Log ticks ``next_ns, next_ns + period_ns, ...`` before ``stop_ns`` are taken from the
    step's third-order continuous extension (``tdense`` @ stages) into ``ybuf``/``tbuf``;
    event functions ``g`` are watched after every accepted step. Returns
    (x, t, h, steps, rejected, nfev, njev, nlu, status, n_logged, next_ns, need, t_event)
    with status 0 at t_stop, 1 step too small, 2 non-finite, 3 too many steps, 4 the log
    buffer cannot take the next step's ``need`` ticks, 5 an event function crossed in the
    step ending at ``t_event`` (x, t: the step's start; redo it located), 7 more than
    ``max_at_once`` events at one instant ``t_event`` (the model chatters; evs[2] names the
    event), 8 the event buffer is full (x, t: the step's start; flush it and call again),
    9 a noisy block's buffer of draws (``nz_buf``, column ``nz_cur[b]`` next) is used up
    before a hit at t (draw more and call again: the hit is then due now), 10 an event
    marked in ``terms`` (terminal) was applied at t (x: the state after its reset; the run
    ends there).

    With ``ev_inside`` the loop locates a crossing itself on the step's continuous
    extension (:func:`find_crossing`), logs the ticks before it, rolls the step back to it,
    applies the resets (generated ``reset_event``) and goes on; each event is recorded in
    ``ebuf_k``/``ebuf_t`` (evs[0] of them; a row of ``ebuf_t`` holds the time, then x and
    d before the reset and after it), evs[1] counting those at one instant. Without
    it the step is handed back (status 5).

    Sample hits: the rates in ``rnext`` (next hit, ns) / ``rperiod`` / ``rate_blocks`` run
    inside the loop (:func:`do_hit`, the generated ``hit``); with no rate (empty arrays)
    the loop steps to ``t_stop`` and the Python driver runs the hits there. ``fa``: the
    model's functions (see the module's docstring).
    """
    n = x.shape[0]
    steps = 0
    rejected = 0
    nfev = 0
    njev = 0
    nlu = 0
    row = np.int64(0)   # not the literal 0: numba would compile do_hit and log_row for both
    u = np.empty((4, n))
    eye = np.eye(n)
    g_new = np.empty(g.shape[0])
    gt = np.empty(g.shape[0])
    which = np.empty(g.shape[0], dtype=np.int64)
    xq = np.empty(n)
    C = np.zeros((tdense.shape[0], n))   # the step's continuous extension, when needed
    weight = np.empty(n)
    # the step's work arrays, written element by element (no temporaries in the loop)
    xi = np.empty(n)
    r = np.empty(n)
    err = np.zeros(n)
    dxl = np.empty(n)
    dfl = np.empty(n)
    eps = 2.220446049250313e-16
    # one exit (the loop breaks with these set): a return at each of its dozen exits made
    # numba lower the release of every live array at each, 1-2 s more compile per loop
    status = 0
    need = 0
    t_event = t
    while t < t_stop:
        if steps >= max_steps:
            status = 3
            t_event = t
            break
        # where this step must land: the next sample hit before stop_ns, else t_stop
        tgt_ns = next_target(rnext, stop_ns)
        t_tgt = t_stop if tgt_ns == stop_ns else tgt_ns / 1e9
        if tgt_ns < stop_ns and t >= t_tgt:
            if not noise_ready(rnext, tgt_ns, rate_blocks, nz_count, nz_cur, nz_ahead):
                status = 9
                t_event = t
                break
            # due now, not yet run (the Python driver ended an event hand-off on it)
            row, next_ns = do_hit(fa, t, x, p, d, y, mask, rnext, rperiod, rate_blocks, tgt_ns,
                                  next_ns, period_ns, cols, ybuf, tbuf, row, nz_first,
                                  nz_count, nz_didx, nz_buf, nz_cur)
            cs[2] = 0.0
            cs[8] = 0.0
            if crossed_at_hit(fa, t, x, p, d, g, g_new, dirs):
                status = 6
                t_event = t
                break
            continue
        h_plan = min(h, h_max)
        landing = t + h_plan * 1.01 >= t_tgt
        hh = t_tgt - t if landing else h_plan
        if cs[8] == 0.0:
            put(f0, call_rhs(fa[RHS], t, x, p, d))
            nfev += 1
            cs[8] = 1.0
        finite = True
        for i in range(n):
            if not np.isfinite(f0[i]):
                finite = False
        rate = 0.0
        acc = 0.0
        x_new = x
        if finite:
            stale = cs[6] == 0.0 or cs[3] != 0.0
            if (stale and cs[2] == 0.0) or cs[6] == 0.0:
                nfev += fd_jacobian(fa, t, x, f0, p, d, color, n_colors, pattern, x_typ, J)
                dt = 1.4901161193847656e-08 * max(abs(t), abs(hh), 1e-300)
                dt = (t + dt) - t
                put(ft, (call_rhs(fa[RHS], t + dt, x, p, d) - f0) / dt)
                nfev += 1
                njev += 1
                cs[6] = 1.0
                cs[2] = 1.0
                cs[4] = 0.0
                cs[7] = np.nan
            cs[3] = 0.0
            key = hh * gamma
            if not abs(cs[7] - key) <= 1e-10 * abs(key):
                for i in range(n):
                    for j in range(n):
                        W[i, j] = eye[i, j] / key - J[i, j]
                lu_factor(W, piv)
                nlu += 1
                cs[7] = key
            fi = f0
            for i in range(4):
                if i == 0:
                    put(r, f0)
                else:
                    put(xi, x)
                    for j in range(i):
                        c = ta[i, j]
                        for k in range(n):
                            xi[k] += c * u[j, k]
                    fi = call_rhs(fa[RHS], t + alpha_sum[i] * hh, xi, p, d)
                    nfev += 1
                    put(r, fi)
                    for j in range(i):
                        c = tc[i, j] / hh
                        for k in range(n):
                            r[k] += c * u[j, k]
                if gamma_sum[i] != 0.0:
                    c = gamma_sum[i] * hh
                    for k in range(n):
                        r[k] += c * ft[k]
                put(u[i], r)
                lu_solve_in_place(W, piv, u[i])
            x_new = x.copy()
            err[:] = 0.0
            for i in range(4):
                cm = tm[i]
                ce = te[i]
                for k in range(n):
                    x_new[k] += cm * u[i, k]
                    err[k] += ce * u[i, k]
            acc = 0.0
            for i in range(n):
                if not np.isfinite(x_new[i]):
                    finite = False
                sc = atol[i] + rtol * max(abs(x[i]), abs(x_new[i]))
                q = err[i] / sc
                acc += q * q
                weight[i] = 1.0 / max(abs(x[i]), x_typ[i])
            if finite:
                c0 = ta[3, 0]
                c1 = ta[3, 1]
                c2 = ta[3, 2]
                c3 = alpha_sum[3] * hh
                for k in range(n):
                    dxl[k] = c0 * u[0, k] + c1 * u[1, k] + c2 * u[2, k]
                    dfl[k] = fi[k] - f0[k] - c3 * ft[k]
                rate = contraction(dfl, dxl, W, piv, J, weight)
        err_norm = np.sqrt(acc / max(n, 1)) if finite else np.inf
        if finite and err_norm <= 1.0:
            t_new = t_tgt if landing else t + hh
            k = count_ticks(next_ns, period_ns, tgt_ns, t_new)
            if row + k + 1 > ybuf.shape[0]:  # one row spare for a log tick at a hit
                status = 4
                need = k + 1
                t_event = t
                break
            nw = 0
            t_hit = t_new
            if watch_events(fa, t_new, x_new, p, d, g, g_new, dirs):
                if not ev_inside:
                    status = 5
                    t_event = t_new
                    break
                if evs[0] + g.shape[0] > ebuf_k.shape[0]:
                    status = 8
                    t_event = t
                    break
                dense_coefficients(tdense, u, C)
                t_hit, nw, k = events_in_step(fa, 0, C, x, t, t_new, hh, p, d, g, g_new, dirs,
                                              gt, xq, which, next_ns, period_ns, tgt_ns, k)
            if k > 0:
                if nw == 0:
                    dense_coefficients(tdense, u, C)
                for _ in range(k):
                    tq = next_ns / 1e9
                    th = (tq - t) / hh
                    for i in range(n):
                        acc_i = C[C.shape[0] - 1, i]
                        for m in range(C.shape[0] - 2, -1, -1):
                            acc_i = C[m, i] + th * acc_i
                        xq[i] = x[i] + th * acc_i
                    log_row(fa, tq, xq, p, d, y, cols, ybuf, row)
                    tbuf[row] = next_ns
                    row += 1
                    next_ns += period_ns
            if nw == 0:
                put(g, g_new)
            # PI control (k = error order + 1 = 3)
            if err_norm == 0.0:
                fac = 5.0
            else:
                fac = 0.9 * err_norm ** (-0.7 / 3.0) * cs[0] ** (0.4 / 3.0)
                fac = min(5.0, max(0.2, fac))
            if cs[1] != 0.0:
                fac = min(fac, 1.0)
            h_next = min(hh * fac, h_max)
            if landing and hh < 0.5 * h_plan:
                h = max(h_next, h_plan)
            else:
                h = max(h_next, h_plan) if landing else h_next
                cs[0] = max(err_norm, 1e-4)
            cs[1] = 0.0
            # the Jacobian policy after an accepted step
            cs[2] = 0.0
            cs[4] += 1.0
            if rate > 0.1:
                cs[3] = 1.0
            elif err_norm > 0.2 and cs[4] > 1.0:
                cs[5] += 1.0
                if cs[5] % 4.0 == 0.0:
                    size = 0.0
                    for i in range(n):
                        size = max(size, abs(err[i]) * weight[i])
                    if size > 0.0 and np.isfinite(size):
                        dx = err * (np.sqrt(eps) / size)
                        df = call_rhs(fa[RHS], t, x + dx, p, d) - f0
                        nfev += 1
                        if contraction(df, dx, W, piv, J, weight) > 1e-3:
                            cs[3] = 1.0
            steps += 1
            if nw > 0:
                # a located event: the step ends there, the resets applied (the step size,
                # the controller's memory and J kept, as the Python driver's reset keeps them)
                evs[1] = evs[1] + 1 if t_hit == t else 1
                if evs[1] > max_at_once:
                    evs[2] = which[0]
                    status = 7
                    t_event = t_hit
                    break
                x = apply_located(fa, 0, C, x, t, hh, t_hit, nw, which, p, d, g, xq, ebuf_k,
                                  ebuf_t, evs, t_new, x_new)
                t = t_hit
                cs[8] = 0.0
                cs[2] = 0.0
                if any_terminal(which, nw, terms):
                    status = 10
                    t_event = t
                    break
                continue
            t = t_new
            x = x_new
            cs[8] = 0.0
            if landing and tgt_ns < stop_ns:
                if not noise_ready(rnext, tgt_ns, rate_blocks, nz_count, nz_cur, nz_ahead):
                    status = 9
                    t_event = t
                    break
                row, next_ns = do_hit(fa, t, x, p, d, y, mask, rnext, rperiod, rate_blocks,
                                      tgt_ns, next_ns, period_ns, cols, ybuf, tbuf, row,
                                      nz_first, nz_count, nz_didx, nz_buf, nz_cur)
                cs[2] = 0.0  # held inputs changed: f and J at this point are new
                if crossed_at_hit(fa, t, x, p, d, g, g_new, dirs):
                    status = 6
                    t_event = t
                    break
        else:
            rejected += 1
            if finite:
                h = hh * max(0.2, 0.9 * err_norm ** (-1.0 / 3.0))
                cs[1] = 1.0
            else:
                h = hh * 0.25
            # retry with the attempt's J and W; a stale J that missed is recomputed
            missed = (not finite) or rate > 1e-3
            cs[3] = 1.0 if (missed and cs[2] == 0.0) else 0.0
            h_floor = max(h_min, 16.0 * eps * max(abs(t), abs(t_stop)))
            if not h >= h_floor:   # NaN included: a NaN step retried for ever
                status = 2 if not finite else 1
                t_event = t
                break
    if status == 0:
        t_event = t
    return x, t, h, steps, rejected, nfev, njev, nlu, status, row, next_ns, need, t_event





@njit
def dopri5_segment(fa, x, t, t_stop, h, rtol, atol, h_min, h_max, p, d, f0, have_f0,
                   err_prev, max_steps, next_ns, period_ns, stop_ns, cols, y, ybuf, tbuf,
                   g, dirs, terms, rnext, rperiod, rate_blocks, mask, ev_inside, ebuf_k,
                   ebuf_t, evs, max_at_once, nz_first, nz_count, nz_didx, nz_buf, nz_cur,
                   nz_ahead):
    """Adaptive Dormand-Prince 5(4) from t towards t_stop.

    PI step control (alpha = 0.7/5, beta = 0.4/5, the safety 0.9 inside the exponents as
    ``PIController``), factor in [0.2, 10];
    RMS error norm with scale atol + rtol*max(|x|, |x_new|). Log ticks come from the
    fourth-order continuous extension and events are watched after every accepted step, as
    in :func:`rosenbrock_segment` (located and applied inside with ``ev_inside``; after an
    event, as after a hit, the FSAL derivative is evaluated afresh), and so are sample hits
    (those of the rates in ``rnext``). Returns (x, t, h, f_last, err_prev,
    steps, rejected, nfev, status, n_logged, next_ns, need, t_event), status as there.
    """
    c2 = 1.0 / 5.0
    c3 = 3.0 / 10.0
    c4 = 4.0 / 5.0
    c5 = 8.0 / 9.0
    a21 = 1.0 / 5.0
    a31 = 3.0 / 40.0
    a32 = 9.0 / 40.0
    a41 = 44.0 / 45.0
    a42 = -56.0 / 15.0
    a43 = 32.0 / 9.0
    a51 = 19372.0 / 6561.0
    a52 = -25360.0 / 2187.0
    a53 = 64448.0 / 6561.0
    a54 = -212.0 / 729.0
    a61 = 9017.0 / 3168.0
    a62 = -355.0 / 33.0
    a63 = 46732.0 / 5247.0
    a64 = 49.0 / 176.0
    a65 = -5103.0 / 18656.0
    b1 = 35.0 / 384.0
    b3 = 500.0 / 1113.0
    b4 = 125.0 / 192.0
    b5 = -2187.0 / 6784.0
    b6 = 11.0 / 84.0
    e1 = 71.0 / 57600.0
    e3 = -71.0 / 16695.0
    e4 = 71.0 / 1920.0
    e5 = -17253.0 / 339200.0
    e6 = 22.0 / 525.0
    e7 = -1.0 / 40.0
    d1 = -12715105075.0 / 11282082432.0
    d3 = 87487479700.0 / 32700410799.0
    d4 = -10690763975.0 / 1880347072.0
    d5 = 701980252875.0 / 199316789632.0
    d6 = -1453857185.0 / 822651844.0
    d7 = 69997945.0 / 29380423.0
    n = x.shape[0]
    steps = 0
    rejected = 0
    nfev = 0
    row = np.int64(0)   # not the literal 0: numba would compile do_hit and log_row for both
    # stage derivatives and work vectors allocated once per segment, filled in place
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    k5 = np.empty(n)
    k6 = np.empty(n)
    k7 = np.empty(n)
    xs = np.empty(n)
    xq = np.empty(n)
    g_new = np.empty(g.shape[0])
    gt = np.empty(g.shape[0])
    which = np.empty(g.shape[0], dtype=np.int64)
    R = np.empty((4, n))
    x = x.copy()
    x_new = np.empty(n)
    if have_f0:
        put(k1, f0)
    else:
        call_into(fa[RHS_INTO], t, x, p, d, k1)
        nfev += 1
    # one exit (the loop breaks with these set): a return at each of its dozen exits made
    # numba lower the release of every live array at each, 1-2 s more compile per loop
    status = 0
    need = 0
    t_event = t
    while t < t_stop:
        if steps >= max_steps:
            status = 3
            t_event = t
            break
        tgt_ns = next_target(rnext, stop_ns)
        t_tgt = t_stop if tgt_ns == stop_ns else tgt_ns / 1e9
        if tgt_ns < stop_ns and t >= t_tgt:
            if not noise_ready(rnext, tgt_ns, rate_blocks, nz_count, nz_cur, nz_ahead):
                status = 9
                t_event = t
                break
            # due now, not yet run (the Python driver ended an event hand-off on it)
            row, next_ns = do_hit(fa, t, x, p, d, y, mask, rnext, rperiod, rate_blocks, tgt_ns,
                                  next_ns, period_ns, cols, ybuf, tbuf, row, nz_first,
                                  nz_count, nz_didx, nz_buf, nz_cur)
            call_into(fa[RHS_INTO], t, x, p, d, k1)
            nfev += 1
            if crossed_at_hit(fa, t, x, p, d, g, g_new, dirs):
                status = 6
                t_event = t
                break
            continue
        hh = min(h, h_max)
        landing = t + hh * 1.01 >= t_tgt
        if landing:
            hh = t_tgt - t
        for i in range(n):
            xs[i] = x[i] + hh * (a21 * k1[i])
        call_into(fa[RHS_INTO], t + c2 * hh, xs, p, d, k2)
        for i in range(n):
            xs[i] = x[i] + hh * (a31 * k1[i] + a32 * k2[i])
        call_into(fa[RHS_INTO], t + c3 * hh, xs, p, d, k3)
        for i in range(n):
            xs[i] = x[i] + hh * (a41 * k1[i] + a42 * k2[i] + a43 * k3[i])
        call_into(fa[RHS_INTO], t + c4 * hh, xs, p, d, k4)
        for i in range(n):
            xs[i] = x[i] + hh * (a51 * k1[i] + a52 * k2[i] + a53 * k3[i] + a54 * k4[i])
        call_into(fa[RHS_INTO], t + c5 * hh, xs, p, d, k5)
        for i in range(n):
            xs[i] = x[i] + hh * (a61 * k1[i] + a62 * k2[i] + a63 * k3[i] + a64 * k4[i]
                                 + a65 * k5[i])
        call_into(fa[RHS_INTO], t + hh, xs, p, d, k6)
        for i in range(n):
            x_new[i] = x[i] + hh * (b1 * k1[i] + b3 * k3[i] + b4 * k4[i] + b5 * k5[i]
                                    + b6 * k6[i])
        call_into(fa[RHS_INTO], t + hh, x_new, p, d, k7)
        nfev += 6
        acc = 0.0
        finite = True
        for i in range(n):
            err_i = hh * (e1 * k1[i] + e3 * k3[i] + e4 * k4[i] + e5 * k5[i] + e6 * k6[i]
                          + e7 * k7[i])
            sc = atol[i] + rtol * max(abs(x[i]), abs(x_new[i]))
            q = err_i / sc
            acc += q * q
            if not np.isfinite(x_new[i]):
                finite = False
        err_norm = np.sqrt(acc / max(n, 1)) if finite else np.inf
        if err_norm <= 1.0:
            t_new = t_tgt if landing else t + hh
            k = count_ticks(next_ns, period_ns, tgt_ns, t_new)
            if row + k + 1 > ybuf.shape[0]:  # one row spare for a log tick at a hit
                status = 4
                need = k + 1
                t_event = t
                break
            nw = 0
            t_hit = t_new
            if watch_events(fa, t_new, x_new, p, d, g, g_new, dirs):
                if not ev_inside:
                    status = 5
                    t_event = t_new
                    break
                if evs[0] + g.shape[0] > ebuf_k.shape[0]:
                    status = 8
                    t_event = t
                    break
                for i in range(n):
                    R[0, i] = x_new[i] - x[i]
                    R[1, i] = hh * k1[i] - R[0, i]
                    R[2, i] = R[0, i] - hh * k7[i] - R[1, i]
                    R[3, i] = hh * (d1 * k1[i] + d3 * k3[i] + d4 * k4[i] + d5 * k5[i]
                                    + d6 * k6[i] + d7 * k7[i])
                t_hit, nw, k = events_in_step(fa, 1, R, x, t, t_new, hh, p, d, g, g_new, dirs,
                                              gt, xq, which, next_ns, period_ns, tgt_ns, k)
            for _ in range(k):
                tq = next_ns / 1e9
                s = (tq - t) / hh
                s1 = 1.0 - s
                for i in range(n):
                    r1 = x_new[i] - x[i]
                    r2 = hh * k1[i] - r1
                    r3 = r1 - hh * k7[i] - r2
                    r4 = hh * (d1 * k1[i] + d3 * k3[i] + d4 * k4[i] + d5 * k5[i]
                               + d6 * k6[i] + d7 * k7[i])
                    xq[i] = x[i] + s * (r1 + s1 * (r2 + s * (r3 + s1 * r4)))
                log_row(fa, tq, xq, p, d, y, cols, ybuf, row)
                tbuf[row] = next_ns
                row += 1
                next_ns += period_ns
            if nw == 0:
                put(g, g_new)
            if err_norm == 0.0:
                fac = 10.0
            else:
                fac = (0.9 / err_norm) ** (0.7 / 5.0) * (max(err_prev, 1e-4) / 0.9) ** (0.4 / 5.0)
                fac = min(10.0, max(0.2, fac))
            h_next = hh * fac
            if landing:
                h_next = max(h_next, h)
            err_prev = max(err_norm, 1e-4)
            steps += 1
            h = h_next
            if nw > 0:
                # a located event: the step ends there, the resets applied
                evs[1] = evs[1] + 1 if t_hit == t else 1
                if evs[1] > max_at_once:
                    evs[2] = which[0]
                    status = 7
                    t_event = t_hit
                    break
                put(x, apply_located(fa, 1, R, x, t, hh, t_hit, nw, which, p, d, g, xq,
                                        ebuf_k, ebuf_t, evs, t_new, x_new))
                t = t_hit
                if any_terminal(which, nw, terms):
                    status = 10
                    t_event = t
                    break
                call_into(fa[RHS_INTO], t, x, p, d, k1)
                nfev += 1
                continue
            t = t_new
            put(x, x_new)
            put(k1, k7)
            if landing and tgt_ns < stop_ns:
                if not noise_ready(rnext, tgt_ns, rate_blocks, nz_count, nz_cur, nz_ahead):
                    status = 9
                    t_event = t
                    break
                row, next_ns = do_hit(fa, t, x, p, d, y, mask, rnext, rperiod, rate_blocks,
                                      tgt_ns, next_ns, period_ns, cols, ybuf, tbuf, row,
                                      nz_first, nz_count, nz_didx, nz_buf, nz_cur)
                # held inputs changed: a new FSAL derivative
                call_into(fa[RHS_INTO], t, x, p, d, k1)
                nfev += 1
                if crossed_at_hit(fa, t, x, p, d, g, g_new, dirs):
                    status = 6
                    t_event = t
                    break
        else:
            rejected += 1
            if not finite:
                h = hh * 0.25
            else:
                h = hh * max(0.2, 0.9 * err_norm ** (-0.2))
            if not (h >= h_min and h >= 1e-15 * max(abs(t), 1.0)):   # NaN included
                status = 2 if not finite else 1
                t_event = t
                break
    if status == 0:
        t_event = t
    return x, t, h, k1, err_prev, steps, rejected, nfev, status, row, next_ns, need, t_event
