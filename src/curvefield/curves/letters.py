"""Block-letter closed curves U, F, M and G (Fig. 4, Sec. VI-B).

Fig. 4 of the paper shows vector fields around four closed planar curves
shaped like the letters U, F, M and G, each given as a sequence of 1000
points. Assumption 1 asks every curve to be simple and closed, so a letter
here is the *outline* of a thick block letter, not a pen stroke.

Two layers are provided:

* :func:`letter_outline` -- the outline polygon (sharp corners);
* :func:`letter_points` -- that polygon with every corner rounded by a
  circular fillet, resampled at points equally spaced in arc length. The
  rounded curve is C^1, as needed by smooth curve fitting downstream.

All coordinates are in the same arbitrary length unit: each letter fits in
the box [-5, 5] x [-5, 5] and its strokes are 2 units wide.
"""

import math
import numbers

import numpy as np

__all__ = ["LETTERS", "letter_outline", "letter_points"]

LETTERS = ("U", "F", "M", "G")

# Outline vertices, counter-clockwise, first vertex not repeated.
# Box [-5, 5] x [-5, 5], stroke width 2.
_U = (
    (-5.0, -5.0), (5.0, -5.0), (5.0, 5.0), (3.0, 5.0),
    (3.0, -3.0), (-3.0, -3.0), (-3.0, 5.0), (-5.0, 5.0),
)
_F = (
    (-5.0, -5.0), (-3.0, -5.0), (-3.0, -1.0), (3.0, -1.0), (3.0, 1.0),
    (-3.0, 1.0), (-3.0, 3.0), (5.0, 3.0), (5.0, 5.0), (-5.0, 5.0),
)
# The V's lower edge is its upper edge shifted down by 2.8, i.e. 2.8 / sqrt(2)
# = 1.98 units perpendicular to the 45-degree diagonals.
_M = (
    (-5.0, -5.0), (-3.0, -5.0), (-3.0, 2.2), (0.0, -0.8), (3.0, 2.2),
    (3.0, -5.0), (5.0, -5.0), (5.0, 5.0), (3.0, 5.0), (0.0, 2.0),
    (-3.0, 5.0), (-5.0, 5.0),
)
# Squared-off G: an outer C whose lower right arm rises to y = 1 and turns
# inward as a bar (spur) ending at x = 0.
_G = (
    (-5.0, -5.0), (5.0, -5.0), (5.0, 1.0), (0.0, 1.0), (0.0, -1.0),
    (3.0, -1.0), (3.0, -3.0), (-3.0, -3.0), (-3.0, 3.0), (5.0, 3.0),
    (5.0, 5.0), (-5.0, 5.0),
)
_OUTLINES = {"U": _U, "F": _F, "M": _M, "G": _G}

# A fillet may use at most this fraction of each adjacent edge, so the two
# fillets sharing an edge never overlap.
_MAX_EDGE_FRACTION = 0.45


def letter_outline(ch):
    """Outline polygon of a block letter (Fig. 4, Sec. VI-B).

    Parameters
    ----------
    ch : str
        One of ``LETTERS`` (``"U"``, ``"F"``, ``"M"``, ``"G"``),
        case-insensitive.

    Returns
    -------
    vertices : ndarray of float64, shape (k, 2)
        Vertices of a simple polygon in counter-clockwise order, first vertex
        not repeated at the end, in length units. The letter fits in the box
        [-5, 5] x [-5, 5] and its strokes are 2 units wide.

    Raises
    ------
    ValueError
        If `ch` is not one of ``LETTERS``.

    Examples
    --------
    >>> letter_outline("u").shape
    (8, 2)
    """
    return np.array(_OUTLINES[_check_letter(ch)], dtype=np.float64)


def letter_points(ch, m=1000, corner_radius=0.3):
    """Points on the rounded outline of a block letter (Fig. 4, Sec. VI-B).

    Every corner of :func:`letter_outline` is replaced by a circular arc of
    radius `corner_radius` tangent to both adjacent edges, which makes the
    closed curve C^1 (tangent continuous). The curve is then sampled at `m`
    points equally spaced in arc length. The paper uses m = 1000.

    Parameters
    ----------
    ch : str
        One of ``LETTERS``, case-insensitive.
    m : int, optional
        Number of points, at least 8. Default 1000.
    corner_radius : float, optional
        Fillet radius in length units, > 0. Default 0.3. At a corner where
        the fillet would use more than 0.45 of the shorter adjacent edge, the
        radius there is reduced so that fillets never overlap.

    Returns
    -------
    points : ndarray of float64, shape (m, 2)
        Points in counter-clockwise order, first point not repeated at the
        end, in length units. The first point is where the fillet of the
        first outline vertex begins.

    Raises
    ------
    ValueError
        If `ch` is not one of ``LETTERS``, `m` is not an integer >= 8, or
        `corner_radius` is not a finite number > 0.

    Examples
    --------
    >>> letter_points("U").shape
    (1000, 2)
    >>> bool(np.all(np.abs(letter_points("G", m=50)) <= 5.0))
    True
    """
    letter = _check_letter(ch)
    m = _check_m(m)
    corner_radius = _check_corner_radius(corner_radius)
    pieces = _filleted_pieces(np.array(_OUTLINES[letter]), corner_radius)
    return _sample_pieces(pieces, m)


# --- input checks ---------------------------------------------------------


def _check_letter(ch):
    if isinstance(ch, str) and ch.upper() in LETTERS:
        return ch.upper()
    raise ValueError(
        f"ch must be one of {', '.join(LETTERS)} (case-insensitive), got {ch!r}"
    )


def _check_m(m):
    # bool is an int subclass but never a meaningful point count.
    if isinstance(m, numbers.Integral) and not isinstance(m, bool) and m >= 8:
        return int(m)
    raise ValueError(f"m must be an integer >= 8, got {m!r}")


def _check_corner_radius(corner_radius):
    ok = isinstance(corner_radius, numbers.Real) and not isinstance(corner_radius, bool)
    if ok and math.isfinite(corner_radius) and corner_radius > 0:
        return float(corner_radius)
    raise ValueError(
        f"corner_radius must be a finite number > 0, got {corner_radius!r}"
    )


# --- geometry -------------------------------------------------------------


def _filleted_pieces(vertices, radius):
    """Split the rounded closed polygon into arcs and straight segments.

    Returns a dict of arrays with one entry per piece, in path order
    (arc at vertex 0, edge 0 -> 1, arc at vertex 1, ...): ``length``,
    ``is_arc``, ``start`` (start point, for segments), ``direction`` (unit,
    for segments), ``center``, ``radius``, ``angle0`` (start angle) and
    ``turn`` (+1 for a left/CCW arc, -1 for a right arc).
    """
    prev = np.roll(vertices, 1, axis=0)
    nxt = np.roll(vertices, -1, axis=0)
    d_in = vertices - prev
    d_out = nxt - vertices
    len_in = np.hypot(d_in[:, 0], d_in[:, 1])
    len_out = np.hypot(d_out[:, 0], d_out[:, 1])
    d_in /= len_in[:, None]
    d_out /= len_out[:, None]

    # Signed turning angle at each vertex; > 0 is a left (convex) turn.
    cross = d_in[:, 0] * d_out[:, 1] - d_in[:, 1] * d_out[:, 0]
    dot = np.sum(d_in * d_out, axis=1)
    alpha = np.arctan2(cross, dot)
    half_tan = np.tan(np.abs(alpha) / 2.0)

    # Distance from the vertex to each tangent point, clamped so that the
    # two fillets on one edge never meet; the radius follows the clamp.
    tangent = radius * half_tan
    tangent_max = _MAX_EDGE_FRACTION * np.minimum(len_in, len_out)
    tangent = np.minimum(tangent, tangent_max)
    radii = tangent / half_tan  # the outlines have no collinear vertices

    arc_start = vertices - tangent[:, None] * d_in
    arc_end = vertices + tangent[:, None] * d_out
    turn = np.sign(alpha)
    left_normal = np.stack([-d_in[:, 1], d_in[:, 0]], axis=1)
    center = arc_start + (turn * radii)[:, None] * left_normal
    angle0 = np.arctan2(arc_start[:, 1] - center[:, 1], arc_start[:, 0] - center[:, 0])
    arc_length = radii * np.abs(alpha)

    # Straight piece i runs from the end of arc i to the start of arc i + 1.
    seg_start = arc_end
    seg_vec = np.roll(arc_start, -1, axis=0) - arc_end
    seg_length = np.hypot(seg_vec[:, 0], seg_vec[:, 1])
    seg_dir = seg_vec / seg_length[:, None]

    k = len(vertices)
    zeros = np.zeros(k)

    def interleave(a, b):
        # Piece order: arc 0, segment 0, arc 1, segment 1, ...
        return np.stack([a, b], axis=1).reshape((2 * k,) + a.shape[1:])

    return {
        "length": interleave(arc_length, seg_length),
        "is_arc": interleave(np.ones(k, bool), np.zeros(k, bool)),
        "start": interleave(arc_start, seg_start),
        "direction": interleave(np.zeros((k, 2)), seg_dir),
        "center": interleave(center, np.zeros((k, 2))),
        "radius": interleave(radii, np.ones(k)),
        "angle0": interleave(angle0, zeros),
        "turn": interleave(turn, zeros),
    }


def _sample_pieces(pieces, m):
    """Sample the closed piecewise path at m points equally spaced in length."""
    lengths = pieces["length"]
    offsets = np.concatenate([[0.0], np.cumsum(lengths)])
    s = offsets[-1] * np.arange(m) / m
    # Piece containing each s; zero-length pieces are never selected.
    j = np.searchsorted(offsets, s, side="right") - 1
    u = s - offsets[j]

    line = pieces["start"][j] + u[:, None] * pieces["direction"][j]
    theta = pieces["angle0"][j] + pieces["turn"][j] * u / pieces["radius"][j]
    arc = pieces["center"][j] + pieces["radius"][j][:, None] * np.stack(
        [np.cos(theta), np.sin(theta)], axis=1
    )
    return np.where(pieces["is_arc"][j][:, None], arc, line)
