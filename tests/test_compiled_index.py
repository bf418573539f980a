"""The exact index of the compiled coarse stage against the full scan and against numpy.

For static curves on R^n with many samples, the compiled kernel finds the coarse
stage's samples through a bounding hierarchy (``_compiled.projection.build_index``)
instead of scanning all ``m`` of them. It must change nothing: the results of the
indexed kernel equal those of the scanning kernel bit for bit (same candidates, same
flags, same refined values), and those of the numpy reference ``project_numpy`` to the
tolerances of ``tests/test_compiled.py``. Query points: on, near and far from the curve,
at 1e6, exactly at samples, at the centre of a circle (a continuum through the whole
closed curve), at the centres of the letters' rounded corners (a continuum through an
arc) and points with exactly tied sampled distances (integer coordinates).
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("numba")

from test_compiled import PROJ_KEYS, assert_projection_equal, spread_over  # the same tolerances

from curvefield import SampledCurve, _compiled
from curvefield._compiled import projection as c_projection
from curvefield._compiled import rows
from curvefield.curves import letter
from curvefield.curves.letters import _OUTLINES, _filleted_pieces
from curvefield.projection import _coarse_geometry, project_numpy

TWO_PI = 2.0 * np.pi
SIZES = (3000, 20000, 100000)


def _circle(m):
    u = np.linspace(0.0, TWO_PI, m, endpoint=False)
    return SampledCurve(2.0 * np.stack([np.cos(u), np.sin(u)], axis=-1) + np.array([0.5, -1.0]))


def _wiggly(m):
    u = np.linspace(0.0, TWO_PI, m, endpoint=False)
    rad = 1.0 + 0.3 * np.sin(7 * u) + 0.1 * np.cos(23 * u)
    return SampledCurve(np.stack([rad * np.cos(u), rad * np.sin(u)], axis=-1))


def _open_spline(m):
    """An open spline through a few waypoints, sampled m times."""
    w = np.array([[0.0, 0.0], [3.0, 1.0], [4.0, 4.0], [1.0, 5.0], [-2.0, 3.0], [-1.0, 0.5]])
    return SampledCurve(w, closed=False, samples=m)


def _letter(m):
    return letter("G", points=m)


CURVES = {"circle": _circle, "letter-G": _letter, "wiggly": _wiggly, "open-spline": _open_spline}
_MEMO = {}


def _curve(name, m):
    key = (name, m)
    if key not in _MEMO:
        _MEMO[key] = CURVES[name](m)
    return _MEMO[key]


def _kernels(curve):
    """The default kernel (indexed for these sizes) and a scanning one of the same curve."""
    k = _compiled.kernel_for(curve, 0.0)
    brute = _compiled._sampled_kernel(curve, 0.0, index=False)
    assert k.indexed and not brute.indexed
    return k, brute


def _points(name, curve, seed=0):
    rng = np.random.default_rng(seed)
    grid, pts = curve._coarse(0.0)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    size = float(np.max(hi - lo))
    on = curve.evaluate(rng.uniform(*curve.s_range, 10), 0.0)
    near = on + rng.normal(scale=0.02 * size, size=on.shape)
    box = rng.uniform(lo - 0.5 * size, hi + 0.5 * size, size=(30, 2))
    far = rng.normal(size=(6, 2))
    far = np.concatenate([1e6 * far / np.linalg.norm(far, axis=-1, keepdims=True), 40.0 * size * far])
    samples = pts[rng.choice(pts.shape[0], 4, replace=False)]
    extra = [np.zeros((0, 2))]
    if name == "circle":  # the centre: every sample as close (continuum), and close to it
        extra.append(np.array([[0.5, -1.0], [0.5 + 1e-9, -1.0], [0.5, -0.9], [0.5 + 1e-3, -1.0 + 2e-3]]))
    if name == "letter-G":  # the centres of the rounded corners: a continuum through an arc
        centres = _filleted_pieces(np.array(_OUTLINES["G"]), 0.3)["center"]
        extra.append(centres[:6])
    if name == "open-spline":  # beyond the ends
        p, q = curve.evaluate(0.0), curve.evaluate(1.0)
        extra.append(np.array([p + [-1.0, -0.5], q + [-0.5, -1.0], p, q]))
    return np.concatenate([on, near, box, far, samples, *extra])


def assert_identical(got, ref):
    for key in PROJ_KEYS:
        np.testing.assert_array_equal(got[key], ref[key], err_msg=key)


def assert_matches_numpy(curve, X, got, ref):
    """``assert_projection_equal`` of tests/test_compiled.py, except the distance where
    both report a continuum of closest points.

    At the centre of a rounded corner the spline's distance has many local minima equal
    to ~1e-6 (the spline is not exactly the arc); which K of them are kept follows the
    round-off of the sampled distances, which differs between numpy (BLAS) and the
    compiled scan: the two already disagree there by ~1e-4 at the letters' default 1000
    samples, without the index. There the flags must be identical and the distances
    agree to the spline's deviation from the arc.
    """
    for key in ("ambiguous", "continuum", "at_endpoint"):
        np.testing.assert_array_equal(got[key], ref[key], err_msg=key)
    cont = ref["continuum"]
    rows = ~cont
    assert_projection_equal(curve, 0.0, X[rows], {k: v[rows] for k, v in got.items()},
                            {k: v[rows] for k, v in ref.items()})
    scale = _coarse_geometry(curve, 0.0)[3]
    assert np.all(np.abs(got["distance"][cont] - ref["distance"][cont]) <= 1e-4 * scale)


@pytest.mark.parametrize("m", SIZES)
@pytest.mark.parametrize("name", list(CURVES))
def test_indexed_equals_scan_and_numpy(name, m):
    curve = _curve(name, m)
    k, brute = _kernels(curve)
    X = _points(name, curve, seed=m)
    got = k.project(X, 0.0)
    assert_identical(got, brute.project(X, 0.0))
    ref = project_numpy(curve, X, 0.0)
    assert_matches_numpy(curve, X, got, ref)
    if name in ("circle", "letter-G"):  # the special points were reached, and flagged
        assert ref["continuum"][-4 if name == "circle" else -6:].any()
        assert got["continuum"].sum() == ref["continuum"].sum() > 0


@pytest.mark.parametrize("name", ["letter-G", "open-spline"])
def test_indexed_options_equal_scan(name):
    """Other tie tolerances, an absolute tie level, K = 1 and K larger than needed."""
    curve = _curve(name, 20000)
    k, brute = _kernels(curve)
    X = _points(name, curve, seed=4)
    for tol, K, atol in ((1e-6, 3, 0.0), (0.0, 1, 0.0), (1e-8, 8, 0.05), (1e-8, 40, 0.5)):
        got = k.project(X, 0.0, tol, K, atol)
        assert_identical(got, brute.project(X, 0.0, tol, K, atol))
    got = k.project(X, 0.0, 1e-8, 8, 0.05)
    assert_matches_numpy(curve, X, got, project_numpy(curve, X, 0.0, 1e-8, 8, 0.05))


def test_exact_ties_keep_the_scans_order():
    """Integer samples and queries: sampled distances tie exactly (symmetric samples, four
    equally close sides at the centre), and the candidates keep the scan's index order."""
    N = 400  # the square [-N, N]^2, one sample per unit of its perimeter: m = 8N
    t = np.arange(-N, N, dtype=float)
    side = np.full_like(t, float(N))
    pts = np.concatenate([np.stack([t, -side], -1), np.stack([side, t], -1),
                          np.stack([-t, side], -1), np.stack([-side, -t], -1)])
    curve = SampledCurve(pts)
    k, brute = _kernels(curve)
    grid, coarse = curve._coarse(0.0)
    assert np.array_equal(coarse, pts)  # the samples are the integer points
    g = np.arange(-N + 40, N - 39, 40, dtype=float)
    X = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    X = np.concatenate([X, [[0.0, 0.0], [0.0, 1.0], [3.0, 0.0], [N + 5.0, 0.0], [0.0, 2.0 * N]]])
    got = k.project(X, 0.0)
    assert_identical(got, brute.project(X, 0.0))
    assert got["ambiguous"][X.shape[0] - 5]  # the centre: four sides
    assert_projection_equal(curve, 0.0, X, got, project_numpy(curve, X, 0.0))


@pytest.mark.parametrize("n", [3, 4])
def test_indexed_in_higher_dimensions(n):
    """A knotted closed curve in R^3 (the unrolled expanded form) and in R^4 (the generic one)."""
    u = np.linspace(0.0, TWO_PI, 6000, endpoint=False)
    cols = [np.sin(u) + 2 * np.sin(2 * u), np.cos(u) - 2 * np.cos(2 * u), -np.sin(3 * u)]
    if n == 4:
        cols.append(0.5 * np.cos(5 * u))
    curve = SampledCurve(np.stack(cols, -1))
    k, brute = _kernels(curve)
    rng = np.random.default_rng(n)
    X = np.concatenate([rng.uniform(-4, 4, (60, n)), curve._coarse(0.0)[1][:3],
                        1e6 * np.eye(n)[:2], np.zeros((1, n))])
    got = k.project(X, 0.0)
    assert_identical(got, brute.project(X, 0.0))
    assert_projection_equal(curve, 0.0, X, got, project_numpy(curve, X, 0.0))


def test_indexed_batch_equals_single_points():
    """The batch split over threads and one point per call give identical bits."""
    curve = _curve("wiggly", 20000)
    k, _ = _kernels(curve)
    X = np.concatenate([_points("wiggly", curve, seed=8)] * 4)
    with spread_over(3):
        assert rows.runs_for(X.shape[0]) > 1
        batch = k.project(X, 0.0)
    for i in range(0, X.shape[0], 13):
        one = k.project(X[i:i + 1], 0.0)
        for key in PROJ_KEYS:
            np.testing.assert_array_equal(one[key][0], batch[key][i], err_msg=key)


@pytest.mark.parametrize("name", ["letter-G", "open-spline", "wiggly"])
def test_indexed_field_equals_scan(name):
    """The fused field kernel goes through the index too, with the scan's bits: the
    closest point, the field's parts, the flags (batch and single points)."""
    curve = _curve(name, 20000)
    k, brute = _kernels(curve)
    X = np.concatenate([_points(name, curve, seed=5)] * 4)
    for Q in (X, X[3:4]):
        with spread_over(3):
            got, status = k.evaluate(Q, 0.0, 1.5, 0, 2.0, with_candidates=True)
        ref, ref_status = brute.evaluate(Q, 0.0, 1.5, 0, 2.0, with_candidates=True)
        assert status == ref_status
        assert set(got) == set(ref) and "psi" in got
        for key in got:
            np.testing.assert_array_equal(got[key], ref[key], err_msg=key)


def test_index_is_used_only_where_it_applies():
    small = _circle(1000)
    assert not _compiled.kernel_for(small, 0.0).indexed  # below INDEX_MIN_SAMPLES: unchanged
    assert _compiled.kernel_for(_curve("circle", 3000), 0.0).indexed
    assert c_projection.INDEX_MIN_SAMPLES <= 3000
    u = np.linspace(0.0, TWO_PI, 3000, endpoint=False)
    torus = SampledCurve(np.stack([u, 1.0 + 0.8 * np.sin(u)], -1), periods=(TWO_PI, None))
    assert not _compiled.kernel_for(torus, 0.0).indexed  # wrapped differences: the scan
    assert not _compiled._sampled_kernel(torus, 0.0, index=True).indexed
    moving = SampledCurve(lambda t: np.stack([np.cos(u) + t, np.sin(u)], -1))
    assert not _compiled.kernel_for(moving, 0.5).indexed  # re-made at each t: the scan
    forced = _compiled._sampled_kernel(small, 0.0, index=True)  # small curves may be forced
    X = _points("circle", small, seed=1)
    assert_identical(forced.project(X, 0.0), _compiled.kernel_for(small, 0.0).project(X, 0.0))


@pytest.mark.parametrize("m, leaf", [(3000, 16), (1001, 7), (17, 16), (16, 16), (5, 1)])
def test_index_structure(m, leaf):
    """Runs tile the samples in order; every sample lies in its nodes' capsules."""
    rng = np.random.default_rng(m)
    pts = np.cumsum(rng.normal(size=(m, 2)), axis=0)
    centre, bT, bsq = c_projection.expanded_terms(pts, False)
    caps, ranges = c_projection.build_index(bT, bsq, leaf)
    M = caps.shape[0]
    P = (M + 1) // 2
    assert P & (P - 1) == 0 and P * leaf >= m  # a complete tree over enough leaves
    leaves = ranges[P - 1:]
    used = leaves[leaves[:, 0] < leaves[:, 1]]
    assert used[0, 0] == 0 and used[-1, 1] == m and np.array_equal(used[1:, 0], used[:-1, 1])
    b = bT.T
    for node in range(M):
        lo, hi = ranges[node]
        if lo >= hi:
            continue
        if node < P - 1:  # an inner node covers exactly its children's runs
            c = 2 * node + 1
            assert lo == ranges[c, 0] and hi == max(ranges[c, 1], ranges[c + 1, 1])
        p, q, inv, rho, rad = caps[node, :2], caps[node, 2:4], caps[node, 4], caps[node, 5], caps[node, 6]
        assert np.array_equal(p, b[lo]) and np.array_equal(q, b[hi - 1])
        d = q - p
        run = b[lo:hi]
        tt = np.clip((run - p) @ d * inv, 0.0, 1.0)
        dist = np.linalg.norm(run - (p + tt[:, None] * d), axis=-1)
        assert np.all(dist <= rho * (1 + 1e-12) + 1e-12)
        assert np.isclose(rad, np.sqrt(bsq[lo:hi].max()))


def test_coarse_geometry_unchanged_by_the_index():
    """The index is built from the kernel's own expanded terms: spacing and scale are numpy's."""
    curve = _curve("letter-G", 20000)
    k, _ = _kernels(curve)
    _, _, spacing, scale = _coarse_geometry(curve, 0.0)
    assert (k.spacing, k.scale) == (spacing, scale)
