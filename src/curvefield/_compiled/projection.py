"""Compiled closest points: the algorithm of :func:`curvefield.projection.project`, per point.

Every step repeats the numpy kernel: the coarse stage over all samples (the same
expanded-square distances about the samples' mean, or plain wrapped differences on a
torus; discrete local minima with the same strict/non-strict rules; candidates within
``margin = 1.25 spacing + tie_atol`` of the smallest, the ``K`` smallest kept, ties in
distance broken by sample order), the flat-minimum (continuum) check on exact distances,
the refinement by bracketed, safeguarded Newton on ``g(s) = -D^T r'`` (the same
secant start, acceptance tests, stopping rule and iteration cap as ``refine``), the
stable sort of the refined candidates, ties, the continuum test and the endpoint flag.

Notes
-----
Where the arithmetic is not the numpy kernel's, the difference is round-off:

- numpy forms the coarse distances with BLAS (``a @ b.T``, fused multiply-adds whose
  order depends on the BLAS build and on the batch size); here the same expanded sums
  are plain products and sums. For a time-varying formula (the deforming saddle) the
  samples change at every ``t`` and the distances are taken directly, ``|x - p|^2``.
- The smallest sample is always a candidate. numpy requires it to be within the margin
  too, which fails by rounding only for points ~1e14 curve sizes away (no candidate is
  left there, and numpy returns ``s = s0`` with an infinite candidate distance).
- ``g`` at the unused end of each candidate's bracket (numpy computes it at both
  neighbours of the sample), and ``r`` at the best candidate again, are not computed.

The results are written into two caller-owned row-per-point arrays; the column layout
is given by :func:`layout` (and decoded by :class:`curvefield._compiled.Kernel`).
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import get_num_threads, njit, prange
from .curves import KIND_SADDLE, coarse_points, difference_norm2, evaluate, measure_coarse, time_factors, wrap

__all__ = ["project_batch", "chunks_for", "layout", "PARALLEL_MIN_POINTS", "REFINE_TOL", "MAX_REFINE_ITER", "FLAT_TOL"]

# The numpy kernel's constants (curvefield.projection), repeated so that this module
# does not import it; tests check that they agree.
REFINE_TOL = 1e-12
EPS = 2.220446049250313e-16  # np.finfo(float).eps
MAX_REFINE_ITER = 100
MAX_WALK = 64  # projection.MAX_WALK
FLAT_TOL = 1e-12

#: Batches smaller than this run on the calling thread (no thread launch).
PARALLEL_MIN_POINTS = 64

_OPTS = dict(cache=True, nogil=True, error_model="numpy")


def layout(n: int, K: int) -> dict:
    """Column slices of the float rows ``F (N, WF)`` and boolean rows ``B (N, WB)``.

    Projection (``project_batch`` and ``evaluate_batch``): ``s``, ``distance``,
    ``point (n)``, ``distance_vector (n)``, ``candidates_s (K)``,
    ``candidates_distance (K)``; booleans ``ambiguous``, ``at_endpoint``, ``continuum``,
    ``tied (K)``. The field (``evaluate_batch`` only) appends ``psi``, ``convergence``,
    ``traversal``, ``feedforward``, ``tangent`` (n each) and ``eta`` to F, and ``at_end``,
    ``saturated``, ``fast``, ``degenerate`` to B. ``K`` is ``min(max_candidates, m)``.
    """
    f = {"s": 0, "distance": 1, "point": slice(2, 2 + n), "distance_vector": slice(2 + n, 2 + 2 * n),
         "candidates_s": slice(2 + 2 * n, 2 + 2 * n + K),
         "candidates_distance": slice(2 + 2 * n + K, 2 + 2 * n + 2 * K)}
    o = 2 + 2 * n + 2 * K
    for i, name in enumerate(("psi", "convergence", "traversal", "feedforward", "tangent")):
        f[name] = slice(o + i * n, o + (i + 1) * n)
    f["eta"] = o + 5 * n
    b = {"ambiguous": 0, "at_endpoint": 1, "continuum": 2, "tied": slice(3, 3 + K),
         "at_end": 3 + K, "saturated": 4 + K, "fast": 5 + K, "degenerate": 6 + K}
    return dict(F=f, B=b, WF_project=o, WF_field=o + 5 * n + 1, WB_project=3 + K, WB_field=7 + K)


# --------------------------------------------------------------------------------------
# Per-call preparation: the coarse samples at t and the terms of the expanded distances
# --------------------------------------------------------------------------------------

@njit(**_OPTS)
def expanded_terms(pts_t, periodic):
    """``(centre, bT, bsq)`` of the coarse stage's expanded distances on R^n (numpy's
    ``_squared_distances``): the samples' mean, the samples about it transposed ``(n, m)``
    and their squared norms ``(m,)``. Zeros on a torus, where they are unused."""
    m, n = pts_t.shape
    centre = np.zeros(n)
    bT = np.zeros((n, m))
    bsq = np.zeros(m)
    if periodic:
        return centre, bT, bsq
    # numpy's mean over axis 0: a running sum of rows in order, then / m; the columns'
    # sums are independent chains (in registers for n <= 3).
    if n == 2:
        a0 = a1 = 0.0
        for k in range(m):
            a0 += pts_t[k, 0]
            a1 += pts_t[k, 1]
        centre[0] = a0 / m
        centre[1] = a1 / m
    elif n == 3:
        a0 = a1 = a2 = 0.0
        for k in range(m):
            a0 += pts_t[k, 0]
            a1 += pts_t[k, 1]
            a2 += pts_t[k, 2]
        centre[0] = a0 / m
        centre[1] = a1 / m
        centre[2] = a2 / m
    else:
        for j in range(n):
            acc = 0.0
            for k in range(m):
                acc += pts_t[k, j]
            centre[j] = acc / m
    for k in range(m):
        acc = 0.0
        for j in range(n):
            v = pts_t[k, j] - centre[j]
            bT[j, k] = v
            acc += v * v
        bsq[k] = acc
    return centre, bT, bsq


@njit(**_OPTS)
def prepare(kind, dynamic, closed, params, knots, coef, offset, grid, pts, periods, periodic, spacing, scale,
            centre, bT, bsq, tf):
    """The coarse data at ``t``: ``(pts_t, spacing, scale, centre, bT, bsq)``.

    Static data is returned as given. For a time-varying formula (``dynamic``), ``pts``
    is its basis: the samples at ``t``, their spacing and scale are computed here, and
    ``bT`` is the samples transposed (``direct`` distances, see :func:`coarse_distances`).
    """
    if not dynamic:
        return pts, spacing, scale, centre, bT, bsq
    m = grid.shape[0]
    n = periods.shape[0]
    pts_t = np.empty((m, n))
    if kind == KIND_SADDLE and not periodic:
        # The samples change at every t: their distances are taken directly (bT holds
        # the samples transposed; see coarse_distances), not in numpy's expanded form.
        spacing, scale, bT = _saddle_coarse(params, pts, tf, closed, pts_t)
        return pts_t, spacing, scale, centre, bT, bsq
    coarse_points(kind, params, knots, coef, offset, closed, grid, pts, tf, pts_t)
    spacing, scale = measure_coarse(pts_t, closed, periods, periodic)
    return pts_t, spacing, scale, centre, np.ascontiguousarray(pts_t.T), bsq


@njit(**_OPTS)
def _saddle_coarse(params, basis, tf, closed, pts_t):
    """The saddle's samples at ``t`` into ``pts_t (m, 3)`` (the values of ``coarse_points``),
    with their spacing and scale (those of ``measure_coarse``: maxima and minima are exact
    in any order) in the same pass, and the samples transposed ``(3, m)``."""
    m = basis.shape[0]
    c1, c2, c3, h0 = params[0], params[1], params[2], params[5]
    c, sr = tf[1], tf[2]
    k3 = c3 * tf[3]
    pT = np.empty((3, m))
    top = 0.0
    f0 = f1 = f2 = 0.0  # the first sample
    p0 = p1 = p2 = 0.0  # the previous one
    lo0 = lo1 = lo2 = hi0 = hi1 = hi2 = 0.0
    for k in range(m):
        cs = basis[k, 0]
        sn = basis[k, 1]
        v0 = c1 * cs
        v1 = c2 * sn
        x0 = c * v0 - sr * v1
        x1 = sr * v0 + c * v1
        x2 = h0 + k3 * cs**2
        pts_t[k, 0] = x0
        pts_t[k, 1] = x1
        pts_t[k, 2] = x2
        pT[0, k] = x0
        pT[1, k] = x1
        pT[2, k] = x2
        if k == 0:
            f0, f1, f2 = x0, x1, x2
            lo0, lo1, lo2, hi0, hi1, hi2 = x0, x1, x2, x0, x1, x2
        else:
            d0, d1, d2 = x0 - p0, x1 - p1, x2 - p2
            acc = d0 * d0 + d1 * d1 + d2 * d2
            top = acc if acc > top else top
            lo0 = x0 if x0 < lo0 else lo0
            lo1 = x1 if x1 < lo1 else lo1
            lo2 = x2 if x2 < lo2 else lo2
            hi0 = x0 if x0 > hi0 else hi0
            hi1 = x1 if x1 > hi1 else hi1
            hi2 = x2 if x2 > hi2 else hi2
        p0, p1, p2 = x0, x1, x2
    if closed:
        d0, d1, d2 = f0 - p0, f1 - p1, f2 - p2
        acc = d0 * d0 + d1 * d1 + d2 * d2
        top = acc if acc > top else top
    spacing = math.sqrt(top)
    scale = max(max(hi0 - lo0, hi1 - lo1), hi2 - lo2)
    return spacing, max(scale, spacing), pT


@njit(**_OPTS)
def coarse_distances(x, pts, periods, periodic, centre, bT, bsq, direct, xa, d2):
    """Squared distances from ``x`` to all coarse samples into ``d2 (m,)``, as numpy's
    ``_squared_distances`` (expanded about the samples' mean on R^n, wrapped plain
    differences on a torus); returns the smallest.

    ``direct``: ``bT (n, m)`` holds the samples themselves, and the distances are the
    plain ``|x - p|^2`` (a time-varying formula, whose expanded terms would cost more
    to form at each t than they save; the two forms differ only by round-off).
    """
    m = d2.shape[0]
    n = x.shape[0]
    if periodic:
        for k in range(m):
            d2[k] = difference_norm2(x, pts[k], periods, periodic)
    elif direct and n == 3:
        x0, x1, x2 = x[0], x[1], x[2]
        b0, b1, b2 = bT[0], bT[1], bT[2]
        for k in range(m):
            e0 = x0 - b0[k]
            e1 = x1 - b1[k]
            e2 = x2 - b2[k]
            d2[k] = e0 * e0 + e1 * e1 + e2 * e2
    elif direct:
        for k in range(m):
            d2[k] = difference_norm2(x, pts[k], periods, periodic)
    else:
        asq = 0.0
        for j in range(n):
            v = x[j] - centre[j]
            xa[j] = v
            asq += v * v
        if n == 2:  # unrolled (the same sums, in the same order): vectorizable
            a0, a1 = xa[0], xa[1]
            b0, b1 = bT[0], bT[1]
            for k in range(m):
                v = asq - 2.0 * (a0 * b0[k] + a1 * b1[k]) + bsq[k]
                d2[k] = v if v > 0.0 else 0.0
        elif n == 3:
            a0, a1, a2 = xa[0], xa[1], xa[2]
            b0, b1, b2 = bT[0], bT[1], bT[2]
            for k in range(m):
                v = asq - 2.0 * (a0 * b0[k] + a1 * b1[k] + a2 * b2[k]) + bsq[k]
                d2[k] = v if v > 0.0 else 0.0
        else:
            for k in range(m):
                ab = 0.0
                for j in range(n):
                    ab += xa[j] * bT[j, k]
                v = asq - 2.0 * ab + bsq[k]
                d2[k] = v if v > 0.0 else 0.0
    # the smallest, with four independent running minima (a minimum is exact in any order)
    l0 = l1 = l2 = l3 = d2[0]
    k = 0
    while k + 4 <= m:
        v0, v1, v2, v3 = d2[k], d2[k + 1], d2[k + 2], d2[k + 3]
        l0 = v0 if v0 < l0 else l0
        l1 = v1 if v1 < l1 else l1
        l2 = v2 if v2 < l2 else l2
        l3 = v3 if v3 < l3 else l3
        k += 4
    while k < m:
        v0 = d2[k]
        l0 = v0 if v0 < l0 else l0
        k += 1
    return min(min(l0, l1), min(l2, l3))


# --------------------------------------------------------------------------------------
# One point
# --------------------------------------------------------------------------------------

@njit(**_OPTS)
def _g(x, s, tf, kind, params, knots, coef, offset, closed, periods, periodic, r, d1, d2):
    """``g(s) = -D(s)^T r'(s)`` (eq. 12)."""
    evaluate(kind, params, knots, coef, offset, closed, s, tf, r, d1, d2)
    acc = 0.0
    for j in range(x.shape[0]):
        D = x[j] - r[j]
        if periodic:
            D = wrap(D, periods[j])
        acc += D * d1[j]
    return -acc


@njit(**_OPTS)
def _refine(x, tf, a, b, ga, gb, tol, kind, params, knots, coef, offset, closed, periods, periodic, r, d1, d2,
            s0, s1):
    """``projection.refine`` for one bracket ``[a, b]`` with ``g(a) = ga``, ``g(b) = gb``,
    after ``projection._walk_to_sign_change``."""
    for _ in range(MAX_WALK):
        if ga > 0.0 and (closed or a > s0):
            w = b - a
            b, gb = a, ga
            a = a - w
            if not closed:
                a = max(a, s0)
            ga = _g(x, a, tf, kind, params, knots, coef, offset, closed, periods, periodic, r, d1, d2)
        elif gb < 0.0 and (closed or b < s1):
            w = b - a
            a, ga = b, gb
            b = b + w
            if not closed:
                b = min(b, s1)
            gb = _g(x, b, tf, kind, params, knots, coef, offset, closed, periods, periodic, r, d1, d2)
        else:
            break
    if ga >= 0.0:
        return a
    if gb <= 0.0:
        return b
    c = a - ga * (b - a) / (gb - ga)
    if not (c > a and c < b):
        c = 0.5 * (a + b)
    n = x.shape[0]
    for _ in range(MAX_REFINE_ITER):
        evaluate(kind, params, knots, coef, offset, closed, c, tf, r, d1, d2)
        g = 0.0
        q1 = 0.0
        q2 = 0.0
        for j in range(n):
            D = x[j] - r[j]
            if periodic:
                D = wrap(D, periods[j])
            g += D * d1[j]
            q1 += d1[j] * d1[j]
            q2 += D * d2[j]
        g = -g
        gp = q1 - q2
        if g >= 0.0:
            b = c
        if g <= 0.0:
            a = c
        newton = c - g / gp
        ok = gp > 0.0 and newton >= a and newton <= b
        nxt = newton if ok else 0.5 * (a + b)
        done = g == 0.0 or (ok and abs(nxt - c) <= tol) or (b - a <= tol)
        if g != 0.0:
            c = nxt
        if done:
            break
    return min(max(c, a), b)


@njit(**_OPTS)
def _wrap_s(s, s0, s1, closed):
    """``Curve.wrap_s`` for one parameter."""
    if closed:
        w = s0 + (s - s0) % (s1 - s0)
        return s0 if w >= s1 else w
    return min(max(s, s0), s1)


@njit(**_OPTS)
def project_point(x, tf, kind, closed, params, knots, coef, offset, grid, pts, periods, periodic,
                  s0, s1, spacing, scale, centre, bT, bsq, direct, K, tie_tolerance, tie_atol,
                  d2buf, near, cidx, cd2, cs, cd, perm, cD, cR, work, frow, brow):
    """Closest point of one query ``x (n,)``; writes one row of F and of B (see :func:`layout`).

    ``tf`` are the curve's time factors (``curves.time_factors``), ``direct`` as in
    :func:`coarse_distances` (True for a time-varying formula). ``K`` is the number of
    candidate slots (already ``min(max_candidates, m)``). The arguments after
    ``tie_atol`` are scratch: ``d2buf (m,)``, ``near (m,)`` int64, ``cidx (K,)`` int64,
    ``cd2, cs, cd (K,)``, ``perm (K,)`` int64, ``cD, cR (K, n)``, ``work (4, n)``.
    """
    m = grid.shape[0]
    n = x.shape[0]
    L = s1 - s0
    r = work[1]
    d1 = work[2]
    d2 = work[3]
    margin = 1.25 * spacing + tie_atol
    flat_tol = FLAT_TOL * scale

    # ----- coarse stage: distances to all samples -----
    lo2 = coarse_distances(x, pts, periods, periodic, centre, bT, bsq, direct, work[0], d2buf)
    lo_d = math.sqrt(lo2)
    level = (lo_d + margin) ** 2
    thr = lo_d + 1e3 * flat_tol
    thr2 = thr * thr
    # Only samples up to lim matter: candidates (<= level), near ones (<= thr2), the best.
    lim = max(level, thr2, lo2)

    # ----- candidates: discrete local minima within the margin, the K smallest -----
    nc = 0
    nn = 0
    best = -1
    hi2 = lo2
    for k in range(m):
        v = d2buf[k]
        hi2 = v if v > hi2 else hi2
        if v > lim:
            continue
        if v <= thr2:
            near[nn] = k
            nn += 1
        # the first smallest sample is always a candidate (numpy's argmin; see the notes)
        if best < 0 and v == lo2:
            best = k
            is_min = True
        elif v > level:
            continue
        elif k == 0:
            if closed:
                is_min = v < d2buf[m - 1] and v <= d2buf[1]
            else:
                is_min = v <= d2buf[1]
        elif k == m - 1:
            if closed:
                is_min = v < d2buf[m - 2] and v <= d2buf[0]
            else:
                is_min = v < d2buf[m - 2]
        else:
            is_min = v < d2buf[k - 1] and v <= d2buf[k + 1]
        if not is_min:
            continue
        # stable insertion by (d2, index)
        pos = nc
        while pos > 0 and cd2[pos - 1] > v:
            pos -= 1
        if pos >= K:
            continue
        top = nc if nc < K else K - 1
        for q in range(top, pos, -1):
            cd2[q] = cd2[q - 1]
            cidx[q] = cidx[q - 1]
        cd2[pos] = v
        cidx[pos] = k
        if nc < K:
            nc += 1
    dmax = math.sqrt(hi2)

    # ----- a continuum of closest points: three samples as close up to round-off -----
    exact_min = np.inf
    for q in range(nn):
        dq = math.sqrt(difference_norm2(x, pts[near[q]], periods, periodic))
        if dq < exact_min:
            exact_min = dq
    count = 0
    for q in range(nn):
        dq = math.sqrt(difference_norm2(x, pts[near[q]], periods, periodic))
        if dq <= exact_min + flat_tol:
            count += 1
    flat = count >= 3

    # ----- refinement of each candidate on its bracket -----
    tol = REFINE_TOL * L
    for q in range(nc):
        k = cidx[q]
        sk = grid[k]
        g_k = _g(x, sk, tf, kind, params, knots, coef, offset, closed, periods, periodic, r, d1, d2)
        if g_k <= 0.0:  # the minimum lies right of the sample
            if closed:
                hi = grid[k + 1] if k < m - 1 else grid[0] + L
            else:
                hi = grid[k + 1] if k < m - 1 else grid[m - 1]
            g_hi = _g(x, hi, tf, kind, params, knots, coef, offset, closed, periods, periodic, r, d1, d2)
            a, b, ga, gb = sk, hi, g_k, g_hi
        else:
            if closed:
                lo = grid[k - 1] if k > 0 else grid[m - 1] - L
            else:
                lo = grid[k - 1] if k > 0 else grid[0]
            g_lo = _g(x, lo, tf, kind, params, knots, coef, offset, closed, periods, periodic, r, d1, d2)
            a, b, ga, gb = lo, sk, g_lo, g_k
        sq = _refine(x, tf, a, b, ga, gb, tol, kind, params, knots, coef, offset, closed, periods, periodic,
                     r, d1, d2, s0, s1)
        sq = _wrap_s(sq, s0, s1, closed)
        # D = x - r(s) to the nearest replica, kept with r for the best and the ties
        evaluate(kind, params, knots, coef, offset, closed, sq, tf, cR[q], d1, d2)
        acc = 0.0
        for j in range(n):
            D = x[j] - cR[q, j]
            if periodic:
                D = wrap(D, periods[j])
            cD[q, j] = D
            acc += D * D
        dq = math.sqrt(acc)
        # stable insertion sort by distance
        pos = q
        while pos > 0 and cd[pos - 1] > dq:
            cd[pos] = cd[pos - 1]
            cs[pos] = cs[pos - 1]
            perm[pos] = perm[pos - 1]
            pos -= 1
        cd[pos] = dq
        cs[pos] = sq
        perm[pos] = q

    s_best = cs[0]
    o_cs = 2 + 2 * n
    o_cd = o_cs + K
    for q in range(K):
        if q < nc:
            frow[o_cs + q] = cs[q]
            frow[o_cd + q] = cd[q]
        else:
            frow[o_cs + q] = s_best
            frow[o_cd + q] = cd[0]

    # ----- the best candidate, ties, continuum, endpoints -----
    b0 = perm[0]
    d_best = cd[0]
    frow[0] = s_best
    frow[1] = d_best
    for j in range(n):
        frow[2 + j] = x[j] - cD[b0, j]
        frow[2 + n + j] = cD[b0, j]
    level_tie = d_best + max(tie_tolerance * scale + 8.0 * EPS * d_best, tie_atol)
    any_tied = False
    brow[3] = True
    step_s = -1.0  # the largest grid interval, measured only when a tie needs it
    for q in range(1, K):
        tq = False
        if q < nc and cd[q] <= level_tie:
            tq = math.sqrt(difference_norm2(cR[perm[q]], cR[b0], periods, periodic)) > spacing
            if not tq:  # two branches through the same point: same point, far in s
                if step_s < 0.0:
                    step_s = 0.0
                    for k in range(m - 1):
                        step_s = max(step_s, grid[k + 1] - grid[k])
                ds = abs(cs[q] - cs[0])
                if closed:
                    ds = min(ds, L - ds)
                tq = ds > 2.0 * step_s
        brow[3 + q] = tq
        any_tied = any_tied or tq
    continuum = (closed and dmax <= level_tie) or flat
    ends = False
    if not closed:
        eps = 4.0 * REFINE_TOL * L
        ends = (s_best - s0 <= eps) or (s1 - s_best <= eps)
    brow[0] = any_tied or continuum
    brow[1] = ends
    brow[2] = continuum


# --------------------------------------------------------------------------------------
# Batches
# --------------------------------------------------------------------------------------

@njit(**_OPTS)
def scratch(m, K, n):
    """Per-thread scratch of :func:`project_point`, as views of two buffers."""
    fb = np.empty(m + 3 * K + 2 * K * n + 4 * n)
    ib = np.empty(m + 2 * K, dtype=np.int64)
    o = m + 3 * K
    cD = fb[o:o + K * n].reshape((K, n))
    cR = fb[o + K * n:o + 2 * K * n].reshape((K, n))
    work = fb[o + 2 * K * n:].reshape((4, n))
    return (fb[:m], ib[:m], ib[m:m + K], fb[m:m + K], fb[m + K:m + 2 * K], fb[m + 2 * K:m + 3 * K],
            ib[m + K:m + 2 * K], cD, cR, work)


@njit(**_OPTS)
def _project_rows(lo, hi, X, tf, kind, closed, params, knots, coef, offset, grid, pts_t, periods, periodic,
                  s0, s1, spacing, scale, centre, bT, bsq, direct, K, tie_tolerance, tie_atol, F, B):
    """Rows ``lo:hi`` of a batch, with their own scratch."""
    d2buf, near, cidx, cd2, cs, cd, perm, cD, cR, work = scratch(grid.shape[0], K, X.shape[1])
    for i in range(lo, hi):
        project_point(X[i], tf, kind, closed, params, knots, coef, offset, grid, pts_t, periods, periodic,
                      s0, s1, spacing, scale, centre, bT, bsq, direct, K, tie_tolerance, tie_atol,
                      d2buf, near, cidx, cd2, cs, cd, perm, cD, cR, work, F[i], B[i])


@njit(**_OPTS)
def is_periodic(periods):
    """Whether any coordinate wraps (a period > 0)."""
    for j in range(periods.shape[0]):
        if periods[j] > 0.0:
            return True
    return False


@njit(parallel=True, **_OPTS)
def project_batch(kind, closed, dynamic, params, knots, coef, offset, grid, pts, periods,
                  s0, s1, spacing, scale, centre, bT, bsq, X, t, tie_tolerance, K, tie_atol, F, B, chunks):
    """Closest points of ``X (N, n)`` on a curve at time ``t`` (the numpy ``project``).

    Parameters
    ----------
    kind, params, knots, coef, offset, closed
        The curve arrays of :mod:`curvefield._compiled.curves`.
    dynamic : bool
        True for a time-varying formula: ``pts`` is then its t-independent basis (see
        ``coarse_points``) and the samples, ``spacing`` and ``scale`` are computed at ``t``.
    grid : float64 (m,)
        Coarse parameters (increasing).
    pts : float64 (m, n)
        Coarse samples ``r(grid)`` (static data) or the basis (``dynamic``).
    periods : float64 (n,)
        Torus periods, ``0`` or NaN for a coordinate that does not wrap.
    s0, s1 : float
        The parameter range.
    spacing, scale : float
        ``projection._coarse_geometry``'s spacing and scale (ignored when ``dynamic``).
    centre, bT, bsq : float64 (n,), (n, m), (m,)
        :func:`expanded_terms` of ``pts`` (ignored when ``dynamic``).
    X : float64 (N, n), C-contiguous
    t, tie_tolerance : float
    K : int
        Candidate slots, ``min(max_candidates, m)``.
    tie_atol : float
    F : float64 (N, WF), B : bool (N, WB)
        Outputs, rows per point, columns as in :func:`layout` (``WF >= WF_project``,
        ``WB >= WB_project``).
    chunks : int
        ``0``: run on the calling thread (no thread launch: single points and small
        batches). ``> 0``: split the rows into that many chunks run by ``prange``
        (see :func:`chunks_for`).
    """
    N = X.shape[0]
    periodic = is_periodic(periods)
    tf = time_factors(kind, params, t)
    pts_t, spacing, scale, centre, bT, bsq = prepare(kind, dynamic, closed, params, knots, coef, offset, grid,
                                                     pts, periods, periodic, spacing, scale, centre, bT, bsq, tf)
    if chunks <= 1:
        for c in range(1):  # (an int64 c: the same specialization as below)
            _project_rows(c, N, X, tf, kind, closed, params, knots, coef, offset, grid, pts_t, periods, periodic,
                          s0, s1, spacing, scale, centre, bT, bsq, dynamic, K, tie_tolerance, tie_atol, F, B)
        return
    for c in prange(chunks):
        _project_rows(c * N // chunks, (c + 1) * N // chunks, X, tf, kind, closed, params, knots, coef, offset,
                      grid, pts_t, periods, periodic, s0, s1, spacing, scale, centre, bT, bsq, dynamic, K,
                      tie_tolerance, tie_atol, F, B)


def chunks_for(N: int) -> int:
    """The ``chunks`` argument for a batch of ``N`` points: 0 below ``PARALLEL_MIN_POINTS``
    points or with one thread, else ``min(N, 8 threads)`` (load balance)."""
    if N < PARALLEL_MIN_POINTS:
        return 0
    threads = get_num_threads()
    return 0 if threads <= 1 else min(N, 8 * threads)
