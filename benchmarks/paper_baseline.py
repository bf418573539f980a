"""The paper's algorithm of Sec. VI-A, written plainly: the baseline of the benchmarks.

One query point at a time: ``m`` equally spaced samples of ``s``, the nearest one, then a
golden-section search on ``[s_k - ds, s_k + ds]``; tangent and ``dD/dt`` by forward
differences; ``Psi_G = -G D/(D + eps)``; eta from eq. (24). This is what the paper
describes, not what curvefield does (curvefield keeps several candidates, refines the
optimality condition to 1e-12 and vectorizes over points).
"""

from __future__ import annotations

import math

import numpy as np

GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


def closest_s(r, x, t, s0, s1, m=1000, tol=1e-10):
    s = np.linspace(s0, s1, m, endpoint=False)
    d = np.linalg.norm(r(s, t) - x, axis=-1)
    k = int(np.argmin(d))
    ds = (s1 - s0) / m
    a, b = s[k] - ds, s[k] + ds

    def f(u):
        return float(np.sum((r(np.array([u]), t)[0] - x) ** 2))

    c, e = b - GOLDEN * (b - a), a + GOLDEN * (b - a)
    fc, fe = f(c), f(e)
    for _ in range(200):  # golden-section search, capped
        if b - a <= tol * (s1 - s0):
            break
        if fc < fe:
            b, e, fe = e, c, fc
            c = b - GOLDEN * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, e, fe
            e = a + GOLDEN * (b - a)
            fe = f(e)
    return 0.5 * (a + b)


def paper_field(r, x, t, v_r, kf, s0=0.0, s1=2.0 * np.pi, m=1000, delta=1e-6, eps=1e-8):
    """Psi(x, t) for one point by Sec. VI-A, with the projected feedforward of eq. (21)."""
    s = closest_s(r, x, t, s0, s1, m)
    p = r(np.array([s]), t)[0]
    T = (r(np.array([s + delta]), t)[0] - p) / delta
    T /= np.linalg.norm(T)
    D = x - p
    dist = float(np.linalg.norm(D))
    s_next = closest_s(r, x, t + delta, s0, s1, m)
    dDdt = (p - r(np.array([s_next]), t + delta)[0]) / delta
    psi_T = -(dDdt - T * float(T @ dDdt))
    G = 2.0 / math.pi * math.atan(kf * dist)
    H = math.sqrt(max(0.0, 1.0 - G * G))
    psi_S = -G * D / (dist + eps) + H * T
    b = float(psi_S @ psi_T)
    eta = -b + math.sqrt(b * b + v_r * v_r - float(psi_T @ psi_T))
    return eta * psi_S + psi_T
