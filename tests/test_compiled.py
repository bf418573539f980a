"""The compiled (numba) kernels against the numpy kernels they port.

Every output of ``curvefield._compiled`` must equal the numpy path's to 1e-9 relative
(plus a tiny absolute term for quantities that vanish, like ``D`` on the curve), and
every boolean flag must be identical, for each supported curve type and for query points
near, far (1e6), on the curve and on the singular set (the centre of a circle, the tie
segment of an ellipse). On the singular set the closest point is decided by round-off
(both implementations are right, and may pick different ones of equally close points):
there the flags and distances must agree, and each implementation's closest point must
be one of the other's tied candidates.

Compilation is paid once per machine (``cache=True``); the module is skipped without numba.
"""

from __future__ import annotations

import contextlib
import pathlib
import subprocess
import sys
import threading

import numpy as np
import pytest

pytest.importorskip("numba")

from curvefield import (
    ArctanGain,
    AssumptionError,
    CustomGain,
    ParametricCurve,
    RationalGain,
    SampledCurve,
    VectorField,
    _compiled,
)
from curvefield import projection as np_projection
from curvefield._compiled import projection as c_projection
from curvefield._compiled import rows
from curvefield._ends import END_FADE_FRACTION
from curvefield.curves import circle, deforming_saddle, ellipse, figure_eight, letter, segment, trefoil
from curvefield.projection import _coarse_geometry
from curvefield.projection import project_numpy as project  # the numpy reference

TWO_PI = 2.0 * np.pi
RTOL = 1e-9
PROJ_KEYS = ("s", "point", "distance_vector", "distance", "ambiguous", "at_endpoint", "candidates_s",
             "candidates_distance", "candidates_distance_vector", "tied", "continuum")
FIELD_KEYS = ("psi", "convergence", "traversal", "feedforward", "eta", "distance", "tangent", "at_end", "saturated")

# ----------------------------------------------------------------------------------------
# Curves (built once per test run)
# ----------------------------------------------------------------------------------------

_U200 = np.linspace(0.0, TWO_PI, 200, endpoint=False)
_CIRCLE_PTS = 2.0 * np.stack([np.cos(_U200), np.sin(_U200)], axis=-1) + np.array([0.5, -1.0])
_U300 = np.linspace(0.0, TWO_PI, 300, endpoint=False)


def _moving_points(t):
    """A circle that translates, grows and wobbles: a time-varying point sequence."""
    rad = 1.5 + 0.2 * t + 0.1 * np.sin(3 * _U300 + t)
    return np.stack([rad * np.cos(_U300) + 0.3 * t, rad * np.sin(_U300) - 0.1 * t], axis=-1)


_TORUS_WIND = np.stack([_U200, 1.0 + 0.8 * np.sin(_U200)], axis=-1)  # winds once around axis 0
_TORUS_LOOP = np.stack([6.0 + 1.2 * np.cos(_U200), 0.2 + 0.9 * np.sin(_U200)], axis=-1)  # crosses the seams
_TORUS_LINE = np.stack([_U200, 0.0 * _U200], axis=-1)  # r = (s, 0): x_2 = pi ties two replicas at one s

CASES = {
    "sampled-circle": (SampledCurve(_CIRCLE_PTS), (0.0,)),
    "letter-U": (letter("U"), (0.0,)),
    "letter-G-open": (SampledCurve(letter("G").points[:700], closed=False), (0.0,)),
    "sampled-moving": (SampledCurve(_moving_points), (0.0, 0.7, 3.25)),
    "sampled-torus-winding": (SampledCurve(_TORUS_WIND, periods=(TWO_PI, None)), (0.0,)),
    "sampled-torus-loop": (SampledCurve(_TORUS_LOOP, periods=(TWO_PI, TWO_PI)), (0.0,)),
    "sampled-torus-line": (SampledCurve(_TORUS_LINE, periods=(TWO_PI, TWO_PI)), (0.0,)),
    "figure-eight": (figure_eight(), (0.0,)),
    "saddle": (deforming_saddle(), (0.0, 10.0, 37.5, -123.4)),
    "trefoil": (trefoil(), (0.0,)),
    "ellipse-2d": (ellipse(2.0, 1.0, (0.3, -0.4)), (0.0,)),
    "ellipse-3d": (ellipse(3.0, 1.5, (0.4, -0.2, 1.0)), (0.0,)),
    "circle": (circle(2.0, (0.5, -1.0)), (0.0,)),
    "segment-2d": (segment((0.0, 0.0), (10.0, 0.0)), (0.0,)),
    "segment-3d": (segment((1.0, -2.0, 0.5), (-3.0, 4.0, 2.0)), (0.0,)),
}


def _special_points(name, curve):
    """Points on the singular set, or at an endpoint, for the curves that have them."""
    if name == "circle":
        return np.array([[0.5, -1.0]])
    if name == "sampled-circle":
        return np.array([[0.5, -1.0]])
    if name == "sampled-torus-line":  # half a period from the line: two replicas tie (eq. 62)
        return np.array([[1.0, np.pi], [4.5, -np.pi], [0.0, np.pi + 1e-9], [2.0, np.pi - 1e-3], [6.0, 3 * np.pi]])
    if name == "ellipse-2d":  # the tie segment |u| < (a^2 - b^2) / a = 1.5 of the major axis
        return np.array([[0.3, -0.4], [0.3 + 0.9, -0.4], [0.3 - 1.2, -0.4], [0.3 + 1.49, -0.4]])
    if name == "ellipse-3d":  # (a^2 - b^2) / a = 2.25
        return np.array([[0.4, -0.2, 1.0], [0.4 + 1.7, -0.2, 1.0], [0.4 - 0.5, -0.2, 3.0]])
    if name.startswith("segment"):
        p, q = curve.evaluate(0.0), curve.evaluate(1.0)
        d = q - p
        return np.array([p - 0.3 * d, q + 0.2 * d, p, q, p + 0.5 * d, p - 1e-13 * d])
    return np.zeros((0, curve.dim))


def _points(name, curve, t, seed=0):
    """Random query points of every kind for ``curve`` at ``t``."""
    rng = np.random.default_rng(seed)
    grid, pts = curve._coarse(t)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    size = float(np.max(hi - lo))
    n = curve.dim
    s_lo, s_hi = curve.s_range
    on_s = rng.uniform(s_lo, s_hi, 12)
    on = curve.evaluate(on_s, t)
    near = on + rng.normal(scale=0.05 * size, size=on.shape)
    box = rng.uniform(lo - 0.5 * size, hi + 0.5 * size, size=(40, n))
    far_dir = rng.normal(size=(8, n))
    far = 1e6 * far_dir / np.linalg.norm(far_dir, axis=-1, keepdims=True)
    samples = pts[rng.choice(pts.shape[0], 4, replace=False)]  # exactly at coarse samples
    return np.concatenate([on, near, box, far, samples, _special_points(name, curve)])


# ----------------------------------------------------------------------------------------
# Comparisons
# ----------------------------------------------------------------------------------------

def _s_diff(curve, a, b):
    d = np.asarray(a, float) - np.asarray(b, float)
    if curve.closed:
        L = curve.length_s
        d = (d + 0.5 * L) % L - 0.5 * L  # s0 and s1 are the same point
    return np.abs(d)


def _close(a, b, atol):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return np.abs(a - b) <= RTOL * np.abs(b) + atol


def _scale(curve, t):
    return _coarse_geometry(curve, t)[3]


def assert_projection_equal(curve, t, X, got, ref):
    scale = _scale(curve, t)
    L = curve.length_s
    atol = 1e-12 * max(scale, 1.0)
    for k in PROJ_KEYS:
        assert got[k].shape == ref[k].shape, k
    for k in ("ambiguous", "continuum", "at_endpoint"):
        np.testing.assert_array_equal(got[k], ref[k], err_msg=k)
    # distances agree everywhere, ties included
    assert np.all(_close(got["distance"], ref["distance"], atol)), np.max(np.abs(got["distance"] - ref["distance"]))
    amb = ref["ambiguous"]
    clear = ~amb
    # where the closest point is unique: every array
    assert np.all(_s_diff(curve, got["s"][clear], ref["s"][clear]) <= RTOL * L)
    for k in ("point", "distance_vector"):
        ok = _close(got[k][clear], ref[k][clear], atol)
        assert np.all(ok), (k, np.max(np.abs(got[k][clear] - ref[k][clear])))
    np.testing.assert_array_equal(got["tied"][clear], ref["tied"][clear])
    assert np.all(_s_diff(curve, got["candidates_s"][clear], ref["candidates_s"][clear]) <= RTOL * L)
    assert np.all(_close(got["candidates_distance"][clear], ref["candidates_distance"][clear], atol))
    assert np.all(_close(got["candidates_distance_vector"][clear], ref["candidates_distance_vector"][clear], atol))
    # on the singular set: each one's closest point is among the other's tied candidates
    for i in np.flatnonzero(amb & ~ref["continuum"]):
        for a, b in ((got, ref), (ref, got)):
            tied_s = b["candidates_s"][i][b["tied"][i]]
            assert np.min(_s_diff(curve, tied_s, a["s"][i])) <= 1e-6 * L, (i, X[i], a["s"][i], tied_s)
    # the closest point is a point of the curve at the reported distance
    p = curve.evaluate(got["s"], t)
    D = curve.difference(X, p)
    assert np.all(_close(np.linalg.norm(D, axis=-1), got["distance"], atol * max(1.0, np.max(np.abs(X)))))


def assert_components_equal(got, ref, v_r, rows=None):
    rows = slice(None) if rows is None else rows
    atol = 1e-12 * max(1.0, v_r)
    for k in FIELD_KEYS:
        a, b = got[k][rows], ref[k][rows]
        assert a.shape == b.shape, k
        if b.dtype == bool:
            np.testing.assert_array_equal(a, b, err_msg=k)
        else:
            ok = _close(a, b, atol if k != "distance" else 1e-11)
            assert np.all(ok), (k, np.max(np.abs(a - b)))


def _compiled_projection(curve, X, t, **kw):
    k = _compiled.kernel_for(curve, t)
    assert k is not None
    return k.project(X, t, **kw)


# ----------------------------------------------------------------------------------------
# The closest point
# ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", list(CASES))
def test_projection_matches_numpy(name):
    curve, times = CASES[name]
    for t in times:
        X = _points(name, curve, t)
        ref = project(curve, X, t)
        got = _compiled_projection(curve, X, t)
        assert_projection_equal(curve, t, X, got, ref)


@pytest.mark.parametrize("name", ["letter-U", "figure-eight", "ellipse-2d", "segment-2d", "sampled-torus-loop"])
def test_projection_options_match_numpy(name):
    """Other tie tolerances, absolute tie levels and candidate counts (K = 1, K > samples)."""
    curve, times = CASES[name]
    t = times[0]
    X = _points(name, curve, t, seed=3)
    for tol, K, atol in ((1e-6, 3, 0.0), (0.0, 1, 0.0), (1e-8, 8, 0.05), (1e-8, 5000, 0.0)):
        ref = project(curve, X, t, tol, K, atol)
        got = _compiled_projection(curve, X, t, tie_tolerance=tol, K=K, tie_atol=atol)
        assert_projection_equal(curve, t, X, got, ref)


def test_special_points_are_flagged_alike():
    """The centre of a circle is a continuum; the ellipse's tie segment is ambiguous (both paths)."""
    c = CASES["circle"][0]
    got = _compiled_projection(c, np.array([[0.5, -1.0]]), 0.0)
    assert got["continuum"][0] and got["ambiguous"][0]
    e = CASES["ellipse-2d"][0]
    X = _special_points("ellipse-2d", e)
    got = _compiled_projection(e, X, 0.0)
    ref = project(e, X, 0.0)
    assert got["ambiguous"].all() and ref["ambiguous"].all()
    np.testing.assert_allclose(got["distance"], ref["distance"], rtol=1e-12)


@contextlib.contextmanager
def spread_over(threads):
    """Batches split over ``threads`` threads, whatever the machine's cores."""
    rows.set_threads(threads)
    try:
        yield
    finally:
        rows.set_threads(None)


def test_batch_equals_loop():
    """The batch split over threads, the serial path and one point per call give identical bits."""
    curve = CASES["letter-U"][0]
    X = _points("letter-U", curve, 0.0, seed=5)
    X = np.concatenate([X] * 8)
    k = _compiled.kernel_for(curve, 0.0)
    with spread_over(3):
        assert rows.runs_for(X.shape[0]) > 1
        batch = k.project(X, 0.0)
    for i in range(0, X.shape[0], 17):
        one = k.project(X[i:i + 1], 0.0)
        for key in PROJ_KEYS:
            np.testing.assert_array_equal(one[key][0], batch[key][i], err_msg=key)


def test_kernels_are_memoized_and_time_checked():
    curve = CASES["figure-eight"][0]
    assert _compiled.kernel_for(curve, 0.0) is _compiled.kernel_for(curve, 5.0)
    moving = CASES["sampled-moving"][0]
    k = _compiled.kernel_for(moving, 0.7)
    assert k.t == 0.7 and not k.supports_field
    with pytest.raises(ValueError, match="built for t = 0.7"):
        k.project(np.zeros((1, 2)), 0.8)


def test_unsupported_curves_and_gains_stay_on_numpy():
    user = ParametricCurve(lambda s, t: np.stack([np.cos(s), 2 * np.sin(s)], axis=-1))
    assert _compiled.kernel_for(user, 0.0) is None
    f = VectorField(circle(), 1.0, CustomGain(lambda d: d / (1 + d)))
    assert _compiled.evaluate(f, np.zeros((1, 2)), 0.0) is None
    moving = VectorField(CASES["sampled-moving"][0], 5.0, ArctanGain(1.0))
    assert _compiled.evaluate(moving, np.zeros((1, 2)), 0.0) is None
    resolve = VectorField(deforming_saddle(), 5.0, ArctanGain(1.0), feedforward="resolve")
    assert _compiled.evaluate(resolve, np.zeros((1, 3)), 0.0) is None


def test_constants_match_the_numpy_kernel():
    from curvefield._compiled import field as c_field

    assert _compiled.GAIN_CODES == {ArctanGain: c_field.GAIN_ARCTAN, RationalGain: c_field.GAIN_RATIONAL}
    assert c_projection.REFINE_TOL == np_projection.REFINE_TOL
    assert c_projection.MAX_REFINE_ITER == np_projection.MAX_REFINE_ITER
    assert c_projection.FLAT_TOL == np_projection.FLAT_TOL
    assert c_field._END_FADE_FRACTION == END_FADE_FRACTION


@pytest.mark.parametrize("name, t", [("saddle", 10.0), ("saddle", -123.4), ("sampled-moving", 0.7),
                                     ("sampled-torus-winding", 0.0), ("letter-G-open", 0.0)])
def test_coarse_geometry_matches_numpy(name, t):
    """The coarse samples, spacing and scale the kernel uses equal projection._coarse_geometry's."""
    from curvefield._compiled.curves import coarse_points, measure_coarse, time_factors

    curve = CASES[name][0]
    grid, pts, spacing, scale = _coarse_geometry(curve, t)
    k = _compiled.kernel_for(curve, t)
    periodic = bool(np.any(k.periods > 0))
    tf = time_factors(k.kind, k.params, t)
    got = c_projection.prepare(k.kind, k.dynamic, k.closed, k.params, k.knots, k.coef, k.offset, k.grid, k.pts,
                               k.periods, periodic, k.spacing, k.scale, k.centre, k.bT, k.bsq, tf)
    np.testing.assert_allclose(got[0], pts, rtol=0, atol=1e-14)
    np.testing.assert_allclose(got[1:3], (spacing, scale), rtol=1e-15)
    if k.dynamic:  # the generic evaluators agree with the fused saddle pass
        out = np.empty_like(pts)
        coarse_points(k.kind, k.params, k.knots, k.coef, k.offset, k.closed, k.grid, k.pts, tf, out)
        np.testing.assert_array_equal(out, got[0])
        np.testing.assert_array_equal(got[4], out.T)
    np.testing.assert_allclose(measure_coarse(np.ascontiguousarray(pts), k.closed, k.periods, periodic),
                               (spacing, scale), rtol=1e-15)


def test_import_curvefield_does_not_import_numba():
    code = "import sys, curvefield; assert 'numba' not in sys.modules, 'numba imported'"
    subprocess.run([sys.executable, "-c", code], check=True)


def _user_curves():
    """Curves only Python can evaluate: their coarse stage is compiled, the rest numpy."""
    def bumpy(s, t):
        return np.stack([np.cos(s) + 0.3 * np.cos(3 * s), np.sin(s), 0.2 * np.sin(2 * s) + 0.1 * t], -1)

    def parabola(s, t):
        return np.stack([s, s ** 2], -1)

    def circle_(s, t):
        return np.stack([2.0 * np.cos(s), 2.0 * np.sin(s)], -1)

    def winding(s, t):  # a loop on the torus T^2 (both angles wind once)
        return np.stack([s, s + 0.5 * np.sin(s)], -1)

    return {"bumpy-3d": (ParametricCurve(bumpy, (0.0, TWO_PI)), np.zeros((1, 3))),
            "parabola-open": (ParametricCurve(parabola, (-1.0, 1.0), closed=False), np.array([[0.0, 2.0]])),
            "circle": (ParametricCurve(circle_, (0.0, TWO_PI)), np.zeros((2, 2))),  # its centre: a continuum
            "torus": (ParametricCurve(winding, (0.0, TWO_PI), periods=(TWO_PI, TWO_PI)), np.array([[1.0, 4.0]]))}


@pytest.mark.parametrize("name", ["bumpy-3d", "parabola-open", "circle", "torus"])
def test_compiled_coarse_stage_of_python_curves_matches_numpy(name):
    """``_compiled.coarse_candidates`` is numpy's ``_candidates``: the same candidates and
    flags, the extreme sampled distances up to round-off; the projections agree."""
    curve, special = _user_curves()[name]
    assert _compiled.kernel_for(curve, 0.5) is None
    t = 0.5
    grid, pts, spacing, scale = _coarse_geometry(curve, t)
    rng = np.random.default_rng(4)
    X = np.concatenate([rng.uniform(pts.min(0) - 1.0, pts.max(0) + 1.0, (400, curve.dim)), special, pts[:3]])
    args = (curve, X, pts, 1.25 * spacing, 8, np_projection.FLAT_TOL * scale)
    ref = np_projection._candidates(*args)
    got = _compiled.coarse_candidates(*args)
    generic = np.ones(X.shape[0], dtype=bool)
    generic[400:400 + special.shape[0]] = False  # exact ties: their order follows round-off
    for a, b, key in zip(got, ref, ("idx", "valid", "dmin", "dmax", "flat")):
        assert a.shape == b.shape and a.dtype == b.dtype, key
        if key in ("dmin", "dmax"):
            assert np.all(np.abs(a - b) <= 1e-12 * (scale + b)), key
        elif key in ("idx", "valid"):
            np.testing.assert_array_equal(a[generic], b[generic], err_msg=key)
        else:
            np.testing.assert_array_equal(a, b, err_msg=key)
    for i in np.flatnonzero(~generic):  # the same candidates, in some order
        assert sorted(got[0][i][got[1][i]]) == sorted(ref[0][i][ref[1][i]])
    if name == "circle":
        assert got[4][-5:-3].all()  # the centre is flat
    mixed = np_projection.project(curve, X, t)  # dispatches to the compiled coarse stage
    assert_projection_equal(curve, t, X, mixed, project(curve, X, t))


# ----------------------------------------------------------------------------------------
# The field
# ----------------------------------------------------------------------------------------

FIELD_CASES = ["sampled-circle", "letter-U", "letter-G-open", "sampled-torus-loop", "sampled-torus-line",
               "figure-eight", "saddle", "trefoil", "ellipse-3d", "circle", "segment-2d", "segment-3d"]
GAINS = [ArctanGain(2.0), RationalGain(0.7)]


def _numpy_sample(field, X, t):
    return field._sample_numpy(X, t, None, numpy_only=True)


@pytest.mark.parametrize("name", FIELD_CASES)
@pytest.mark.parametrize("gain", GAINS, ids=["arctan", "rational"])
def test_field_matches_numpy(name, gain):
    curve, times = CASES[name]
    v_r = 4.0  # above the saddle's speed |Pi_T dr/dt| everywhere
    for normalized in (True, False):
        for reverse in (False, True):
            field = VectorField(curve, v_r, gain, normalized=normalized, reverse=reverse)
            for t in times[:2]:
                X = _points(name, curve, t, seed=7)
                got = _compiled.evaluate(field, X, t, with_candidates=True)
                ref = _numpy_sample(field, X, t)
                assert set(_compiled.evaluate(field, X[:2], t)) == set(ref)  # the keys of _sample
                clear = ~ref["ambiguous"]
                # end to end where the closest point is unique
                assert_components_equal(got, ref, v_r, clear)
                for k in ("ambiguous", "s", "distance_vector", "closest_point"):
                    assert got[k].shape == ref[k].shape
                np.testing.assert_array_equal(got["ambiguous"], ref["ambiguous"])
                # the components kernel alone, at the compiled closest points (ties included)
                alone = field._components(X, t, got["s"], got["distance_vector"], got["at_endpoint"])
                assert_components_equal(got, alone, v_r)


def test_open_curve_end_flags():
    """at_end at the final endpoint (s1, or s0 when reversed), with traversal dropped."""
    curve = CASES["segment-2d"][0]
    X = np.array([[12.0, 1.0], [-2.0, -1.0], [5.0, 3.0], [10.0, 0.0]])
    for reverse in (False, True):
        field = VectorField(curve, 1.0, ArctanGain(1.0), reverse=reverse)
        got = _compiled.evaluate(field, X, 0.0)
        ref = _numpy_sample(field, X, 0.0)
        assert_components_equal(got, ref, 1.0)
        expect = [False, True, False, False] if reverse else [True, False, False, True]
        np.testing.assert_array_equal(got["at_end"], expect)


def test_fast_curve_raises_like_numpy_and_saturates_like_numpy():
    """Assumption 3 fails for a slow robot on the deforming saddle: same error, same saturation."""
    curve = deforming_saddle(omega1=0.5)
    X = _points("saddle", curve, 3.0, seed=11)
    raising = VectorField(curve, 0.5, ArctanGain(1.0))
    with pytest.raises(AssumptionError) as np_err:
        _numpy_sample(raising, X, 3.0)
    assert _compiled.evaluate(raising, X, 3.0) is None  # the compiled engine hands the raise to numpy
    with pytest.raises(AssumptionError) as c_err:
        raising._sample(X, 3.0, None)
    assert str(c_err.value) == str(np_err.value)
    saturating = VectorField(curve, 0.5, ArctanGain(1.0), on_fast_curve="saturate")
    got = _compiled.evaluate(saturating, X, 3.0)
    assert got is not None
    ref = _numpy_sample(saturating, X, 3.0)
    assert ref["saturated"].any() and not ref["saturated"].all()
    assert_components_equal(got, ref, 0.5, ~ref["ambiguous"])


def test_single_point_field_equals_batch_row():
    field = VectorField(figure_eight(), 1.2, ArctanGain(2.0))
    X = _points("figure-eight", field.curve, 0.0, seed=2)
    X = np.concatenate([X] * 3)
    batch = _compiled.evaluate(field, X, 0.0)
    for i in range(0, X.shape[0], 23):
        one = _compiled.evaluate(field, X[i:i + 1], 0.0)
        for key in FIELD_KEYS:
            np.testing.assert_array_equal(one[key][0], batch[key][i], err_msg=key)


@pytest.mark.parametrize("name", ["letter-U", "saddle", "segment-3d", "sampled-torus-loop"])
def test_calling_the_field_equals_its_sample(name):
    """``field(x, t)`` takes the lean compiled path (``_compiled.psi``): the same bits as
    ``_compiled.evaluate``'s ``psi``, one point or a batch, and numpy's values."""
    curve, times = CASES[name]
    field = VectorField(curve, 4.0, ArctanGain(2.0))
    t = times[-1]
    X = _points(name, curve, t, seed=3)
    assert _compiled.psi(field, X, t) is not None
    full = _compiled.evaluate(field, X, t)["psi"]
    np.testing.assert_array_equal(field(X, t), full)
    for i in range(0, X.shape[0], 17):
        np.testing.assert_array_equal(field(X[i], t), full[i])
    ref = _numpy_sample(field, X, t)
    clear = ~ref["ambiguous"]
    assert np.all(_close(field(X, t)[clear], ref["psi"][clear], 1e-9))


def test_calling_the_field_on_a_fast_curve_raises_like_numpy():
    """The lean path hands a failing status back to the full path, which raises."""
    curve = deforming_saddle(omega1=0.5)
    X = _points("saddle", curve, 3.0, seed=11)
    raising = VectorField(curve, 0.5, ArctanGain(1.0))
    assert _compiled.psi(raising, X, 3.0) is None
    with pytest.raises(AssumptionError) as np_err:
        _numpy_sample(raising, X, 3.0)
    with pytest.raises(AssumptionError) as call_err:
        raising(X, 3.0)
    assert str(call_err.value) == str(np_err.value)


@pytest.mark.parametrize("name", ["ellipse-2d", "circle", "sampled-circle", "sampled-torus-line"])
def test_previous_command_breaks_ties_like_numpy(name):
    """Sec. III item 3 on the compiled projection: the same choice as the numpy path."""
    curve = CASES[name][0]
    X = np.concatenate([_special_points(name, curve), _points(name, curve, 0.0, seed=9)[:10]])
    field = VectorField(curve, 1.5, ArctanGain(1.0))
    for prev in (np.array([0.3, 1.0]), np.array([-1.0, -0.2])):
        P = np.broadcast_to(prev, X.shape)
        got = field._sample(X, 0.0, P)  # dispatched to the compiled kernel
        ref = field._sample_numpy(X, 0.0, P, numpy_only=True)
        assert set(got) == set(ref)
        assert_components_equal(got, ref, 1.5)
        for k in ("s", "closest_point", "distance_vector"):
            assert np.all(_close(got[k], ref[k], 1e-12)), k


def test_a_changed_source_drops_every_cached_kernel(tmp_path):
    """numba checks only a function's own file: an edit to any kernel module must drop the
    cache; an edit to a module without kernels keeps it."""
    from curvefield._compiled._jit import STAMP, drop_stale_cache

    (tmp_path / "curves.py").write_text("x = 1\n")
    (tmp_path / "field.py").write_text("y = 2\n")
    (tmp_path / "rows.py").write_text("z = 3\n")
    cache = tmp_path / "__pycache__"
    cache.mkdir()
    kernels = [cache / "curves.f-1.py311.nbi", cache / "field.g-2.py311.1.nbc"]
    for f in kernels:
        f.write_bytes(b"machine code")
    assert drop_stale_cache(tmp_path)  # no stamp yet: dropped
    assert not any(f.exists() for f in kernels) and (cache / STAMP).exists()
    for f in kernels:
        f.write_bytes(b"machine code")
    assert not drop_stale_cache(tmp_path)  # unchanged sources: kept
    assert all(f.exists() for f in kernels)
    (tmp_path / "rows.py").write_text("z = 4\n")  # no kernels there
    assert not drop_stale_cache(tmp_path)
    (tmp_path / "field.py").write_text("y = 3\n")  # the other kernel module changed
    assert drop_stale_cache(tmp_path)
    assert not any(f.exists() for f in kernels)


def test_the_stamp_covers_every_module_with_kernels():
    from curvefield._compiled._jit import KERNEL_MODULES

    folder = pathlib.Path(_compiled.__file__).parent
    defining = {f.name for f in folder.glob("*.py") if "@njit" in f.read_text() or f.name == "_jit.py"}
    assert defining == set(KERNEL_MODULES)


@pytest.mark.parametrize("name", ["letter-U", "saddle", "segment-3d", "sampled-torus-loop", "figure-eight"])
def test_one_point_call_equals_the_general_path(name):
    """``field(x, t)`` for one point takes the fixed-argument call (``_compiled.OnePoint``):
    bit for bit the row of a batch, for every point and time, and numpy's values."""
    curve, times = CASES[name]
    field = VectorField(curve, 4.0, ArctanGain(2.0))
    X = _points(name, curve, times[-1], seed=5)
    for t in times:
        batch = field(X, t)
        for i in range(0, X.shape[0], 7):
            np.testing.assert_array_equal(field(X[i].copy(), t), batch[i])
    assert isinstance(field._one_point, _compiled.OnePoint)
    ref = _numpy_sample(field, X, times[-1])
    clear = ~ref["ambiguous"]
    got = np.array([field(x.copy(), times[-1]) for x in X])
    assert np.all(_close(got[clear], ref["psi"][clear], 1e-9))


def test_one_point_call_follows_the_fields_settings_and_checks_its_input():
    curve = CASES["letter-U"][0]
    field = VectorField(curve, 1.0, ArctanGain(2.0))
    x = np.array([1.0, 2.0])
    first = field(x, 0.0)
    assert isinstance(field._one_point, _compiled.OnePoint)
    field.v_r = 2.5  # a changed setting makes the call again
    assert field._one_point is None
    np.testing.assert_array_equal(field(x, 0.0), VectorField(curve, 2.5, ArctanGain(2.0))(x, 0.0))
    assert np.linalg.norm(field(x, 0.0)) == pytest.approx(2.5) and np.linalg.norm(first) == pytest.approx(1.0)
    strided = np.array([1.0, 9.0, 2.0])[::2]  # not contiguous: the general path, the same values
    np.testing.assert_array_equal(field(strided, 0.0), field(x, 0.0))
    for bad in (np.array([np.nan, 0.0]), np.array([1e200, 0.0])):
        with pytest.raises(ValueError, match="x"):
            field(bad, 0.0)
    with pytest.raises(ValueError, match="t"):
        field(x, float("inf"))
    fast = VectorField(deforming_saddle(omega1=0.5), 0.5, ArctanGain(1.0))
    p = _points("saddle", fast.curve, 3.0, seed=11)
    with pytest.raises(AssumptionError):
        for q in p:
            fast(q.copy(), 3.0)


def test_rows_cover_the_batch_once_and_or_the_statuses():
    """run_rows: every row in exactly one run, runs of consecutive rows, statuses OR'd."""
    seen = []
    lock = threading.Lock()

    def fn(tag, lo, hi):
        with lock:
            seen.append((lo, hi))
        return 4 if lo == 0 else (1 if hi == N else 0)

    N = 10 * rows.MIN_ROWS_PER_RUN
    with spread_over(3):
        assert rows.run_rows(fn, ("x",), N) == 5
        assert len(seen) == rows.runs_for(N) > 1
    cover = np.zeros(N, dtype=int)
    for lo, hi in seen:
        cover[lo:hi] += 1
    assert (cover == 1).all()
    seen.clear()
    assert rows.run_rows(fn, ("x",), rows.PARALLEL_MIN_POINTS - 1) == 4 and len(seen) == 1  # small: one run


def test_set_threads_rejects_bad_counts():
    for bad in (0, -1, 1.5, True, "2"):
        with pytest.raises(ValueError, match="n must be a positive int or None"):
            rows.set_threads(bad)
    with spread_over(1):
        assert rows.threads() == 1 and rows.runs_for(10**6) == 1


def test_the_compiled_engine_does_not_import_the_modules_that_choose_it():
    """No circle: projection.py and field.py choose the engine and call it; the compiled
    engine imports the curves, the gains and itself, never them back."""
    import ast

    folder = pathlib.Path(_compiled.__file__).parent
    for path in folder.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level >= 2:
                top = (node.module or "").split(".")[0]
                names = {a.name for a in node.names}
                assert top not in ("projection", "field", "_one_point", "guidance"), (path.name, node.module)
                assert not (node.module is None and names & {"projection", "field"}), (path.name, names)
            if isinstance(node, ast.Import):
                for a in node.names:
                    assert a.name not in ("curvefield.projection", "curvefield.field"), (path.name, a.name)
