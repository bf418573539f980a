"""Tests for the block-letter curves of Fig. 4, Sec. VI-B.

Every property is recomputed here from first principles (shoelace area,
segment intersection, point-to-segment distance), not taken from the module.
"""

import math

import numpy as np
import pytest

from curvefield.curves.letters import LETTERS, letter_outline, letter_points

# Block-letter areas from a stroke decomposition of a 10 x 10 letter with
# strokes 2 wide (length x width of each stroke, overlaps counted once).
EXPECTED_AREA = {
    "U": 2 * (10 * 2) + 6 * 2,  # two legs + bottom bar between them
    "F": 10 * 2 + 8 * 2 + 6 * 2,  # stem + top bar + shorter middle bar
    "M": 2 * (10 * 2) + 2 * (3 * math.sqrt(2)) * 2,  # legs + two diagonals
    "G": 2 * (10 * 2) + 6 * 2 + 4 * 2 + 3 * 2,  # bars + stem + right arm + spur
}
RADIUS = 0.3


# --- independent geometry helpers ------------------------------------------


def shoelace_area(p):
    x, y = p[:, 0], p[:, 1]
    return 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)


def _orient(a, b, c):
    # Twice the signed area of triangle abc, for arrays of points (..., 2).
    return (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (
        b[..., 1] - a[..., 1]
    ) * (c[..., 0] - a[..., 0])


def _within_box(a, b, c, eps):
    # c lies in the bounding box of segment ab (used when c is collinear).
    lo = np.minimum(a, b) - eps
    hi = np.maximum(a, b) + eps
    return np.all((c >= lo) & (c <= hi), axis=-1)


def segments_intersect(a, b, c, d, eps=1e-12):
    """Whether closed segments ab and cd meet (touching counts), vectorized."""
    d1, d2 = _orient(c, d, a), _orient(c, d, b)
    d3, d4 = _orient(a, b, c), _orient(a, b, d)
    proper = (d1 * d2 < 0) & (d3 * d4 < 0)
    touch = (
        ((np.abs(d1) <= eps) & _within_box(c, d, a, eps))
        | ((np.abs(d2) <= eps) & _within_box(c, d, b, eps))
        | ((np.abs(d3) <= eps) & _within_box(a, b, c, eps))
        | ((np.abs(d4) <= eps) & _within_box(a, b, d, eps))
    )
    return proper | touch


def non_adjacent_edge_pairs(n):
    # Edges i = (p[i], p[i+1]) of a closed polygon; adjacent edges share a vertex.
    i, j = np.triu_indices(n, k=2)
    keep = ~((i == 0) & (j == n - 1))
    return i[keep], j[keep]


def is_simple(p):
    q = np.roll(p, -1, axis=0)
    i, j = non_adjacent_edge_pairs(len(p))
    return not np.any(segments_intersect(p[i], q[i], p[j], q[j]))


def point_segment_distance(x, a, b):
    """Distance from points x to segments ab, broadcast over leading axes."""
    ab = b - a
    t = np.sum((x - a) * ab, axis=-1) / np.sum(ab * ab, axis=-1)
    t = np.clip(t, 0.0, 1.0)
    closest = a + t[..., None] * ab
    return np.linalg.norm(x - closest, axis=-1)


def distance_to_boundary(x, polygon):
    a = polygon[None, :, :]
    b = np.roll(polygon, -1, axis=0)[None, :, :]
    return point_segment_distance(x[:, None, :], a, b).min(axis=1)


def chords(p):
    # Closed polygon chords, including last -> first.
    return np.roll(p, -1, axis=0) - p


def turning_angles(p):
    c = chords(p)
    n = np.roll(c, -1, axis=0)
    cross = c[:, 0] * n[:, 1] - c[:, 1] * n[:, 0]
    return np.arctan2(cross, np.sum(c * n, axis=1))


# --- sanity of the helpers themselves ----------------------------------------


def test_helpers_detect_self_intersection_and_touching():
    bowtie = np.array([[0, 0], [1, 1], [1, 0], [0, 1]], float)
    assert not is_simple(bowtie)
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    assert is_simple(square)
    assert shoelace_area(square) == pytest.approx(1.0)
    # A vertex touching a non-adjacent edge is not simple either.
    touching = np.array([[0, 0], [2, 0], [2, 2], [1, 0.0], [0, 2]], float)
    assert not is_simple(touching)


# --- outline polygons --------------------------------------------------------


@pytest.mark.parametrize("ch", LETTERS)
def test_outline_is_simple_ccw_polygon(ch):
    p = letter_outline(ch)
    assert p.dtype == np.float64 and p.ndim == 2 and p.shape[1] == 2
    assert np.all(np.isfinite(p))
    assert len(np.unique(p, axis=0)) == len(p)  # no repeated vertex
    # No collinear (or duplicate) consecutive vertices.
    c = chords(p)
    n = np.roll(c, -1, axis=0)
    assert np.all(np.abs(c[:, 0] * n[:, 1] - c[:, 1] * n[:, 0]) > 1e-9)
    assert is_simple(p)
    assert shoelace_area(p) > 0  # counter-clockwise


@pytest.mark.parametrize("ch", LETTERS)
def test_outline_size_and_area(ch):
    p = letter_outline(ch)
    assert np.all(np.abs(p) <= 5.5)
    extent = p.max(axis=0) - p.min(axis=0)
    assert np.all(extent >= 8.0)
    assert abs(p.mean(axis=0)).max() < 1.5  # centred near the origin
    assert shoelace_area(p) == pytest.approx(EXPECTED_AREA[ch], rel=0.1)


@pytest.mark.parametrize("ch", LETTERS)
def test_outline_strokes_and_gaps_are_not_thin(ch):
    # Non-adjacent edges stay well apart: strokes (~2 wide) and the gaps
    # between them are clearly visible and no inner corner is degenerate.
    p = letter_outline(ch)
    q = np.roll(p, -1, axis=0)
    for i, j in zip(*non_adjacent_edge_pairs(len(p))):
        gap = min(
            point_segment_distance(p[i], p[j], q[j]),
            point_segment_distance(q[i], p[j], q[j]),
            point_segment_distance(p[j], p[i], q[i]),
            point_segment_distance(q[j], p[i], q[i]),
        )
        assert gap >= 1.5, (ch, i, j, gap)


def test_outline_is_case_insensitive():
    for ch in LETTERS:
        np.testing.assert_array_equal(letter_outline(ch.lower()), letter_outline(ch))


def test_outline_returns_a_fresh_array():
    p = letter_outline("U")
    p[0] = 99.0
    assert letter_outline("U")[0, 0] != 99.0


# --- rounded, resampled curves -----------------------------------------------


@pytest.mark.parametrize("ch", LETTERS)
def test_points_shape_and_spacing(ch):
    p = letter_points(ch)
    assert p.shape == (1000, 2) and p.dtype == np.float64
    assert np.all(np.isfinite(p))
    h = np.linalg.norm(chords(p), axis=1)
    # Equal arc-length spacing; last -> first included (first not repeated).
    assert np.all(np.abs(h - h.mean()) <= 0.01 * h.mean())
    # No self-approach: all pairwise distances >= half the spacing.
    dist = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=-1)
    np.fill_diagonal(dist, np.inf)
    assert dist.min() >= 0.5 * h.mean()


@pytest.mark.parametrize("ch", LETTERS)
@pytest.mark.parametrize("m", [8, 37, 400])
def test_points_count(ch, m):
    assert letter_points(ch, m=m).shape == (m, 2)


@pytest.mark.parametrize("ch", LETTERS)
def test_points_form_simple_ccw_curve(ch):
    p = letter_points(ch, m=400)
    assert is_simple(p)
    assert shoelace_area(p) > 0
    # One full counter-clockwise turn of the tangent.
    assert turning_angles(p).sum() == pytest.approx(2 * math.pi)


@pytest.mark.parametrize("ch", LETTERS)
def test_points_stay_within_radius_of_outline(ch):
    outline = letter_outline(ch)
    p = letter_points(ch, corner_radius=RADIUS)
    assert distance_to_boundary(p, outline).max() <= RADIUS + 1e-9
    # Each fillet changes the area by at most its corner kite, r * t with
    # t = r tan(turn / 2) <= r tan(67.5 deg) < 2.5 r for turns up to 135 deg.
    bound = len(outline) * 2.5 * RADIUS**2
    assert abs(shoelace_area(p) - shoelace_area(outline)) <= bound


@pytest.mark.parametrize("ch", LETTERS)
def test_points_are_tangent_continuous(ch):
    # On a fillet of radius r sampled at arc spacing h, consecutive chords
    # turn by h / r; straight parts turn by 0. An unrounded 90-degree corner
    # would show a jump near pi / 2. The spacing h = perimeter / 1000 is
    # 0.05 (F) to 0.07 (G, the longest outline), so h / r is 0.17 to 0.23:
    # the bound is set from the measured spacing, not a fixed 0.2.
    p = letter_points(ch, m=1000, corner_radius=RADIUS)
    h = np.linalg.norm(chords(p), axis=1).mean()
    turn = np.abs(turning_angles(p))
    assert turn.max() <= 1.05 * h / RADIUS
    assert turn.max() < 0.25


@pytest.mark.parametrize("ch", LETTERS)
def test_large_radius_is_clamped_and_curve_stays_simple(ch):
    # A radius far larger than the strokes must be clamped per corner.
    p = letter_points(ch, m=400, corner_radius=5.0)
    assert np.all(np.isfinite(p))
    assert is_simple(p)
    assert shoelace_area(p) > 0
    h = np.linalg.norm(chords(p), axis=1)
    assert np.all(np.abs(h - h.mean()) <= 0.01 * h.mean())
    assert np.all(np.abs(p) <= 5.0 + 1e-9)


def test_small_radius_approaches_outline():
    outline = letter_outline("M")
    p = letter_points("M", m=2000, corner_radius=1e-3)
    assert distance_to_boundary(p, outline).max() <= 1e-3 + 1e-9
    assert shoelace_area(p) == pytest.approx(shoelace_area(outline), abs=1e-2)


def test_points_are_case_insensitive_and_accept_numpy_scalars():
    a = letter_points("g", m=np.int64(64), corner_radius=np.float32(0.3))
    np.testing.assert_allclose(a, letter_points("G", m=64), atol=1e-6)


# --- input validation ----------------------------------------------------------


@pytest.mark.parametrize("bad", ["A", "", "UF", " U", 1, None])
def test_bad_letter_raises(bad):
    with pytest.raises(ValueError, match="ch") as info:
        letter_outline(bad)
    message = str(info.value)
    assert repr(bad) in message
    assert all(ch in message for ch in LETTERS)
    with pytest.raises(ValueError, match="ch"):
        letter_points(bad)


@pytest.mark.parametrize("bad", [7, 0, -5, 10.0, True, "100", None])
def test_bad_m_raises(bad):
    with pytest.raises(ValueError, match="m must"):
        letter_points("U", m=bad)


@pytest.mark.parametrize("bad", [0, 0.0, -0.3, math.nan, math.inf, "0.3", None, True])
def test_bad_corner_radius_raises(bad):
    with pytest.raises(ValueError, match="corner_radius"):
        letter_points("U", corner_radius=bad)
