"""A register machine, compiled once, that evaluates a formula curve's program for one ``s``.

A formula curve (:func:`curvefield.curves.from_formulas`) reaches the compiled kernels
as ``kind = KIND_PROGRAM`` with its program encoded in the float64 ``params`` array
(built by :func:`curvefield._compiled.formulas.assemble`). One machine interprets every
program, so no code is compiled per curve: numba compiles this module once per machine
(``cache=True``).

The program is a list of instructions ``(op, dst, a, b)``: ``reg[dst] = op(reg[a], reg[b])``
(``b = a`` for a function of one argument), in an order where every operand is written
before it is read, each packed into one float64 (:func:`pack`: 5 bits of opcode and 16
bits per register, 53 bits, exact). Registers are numbered by what they depend on:

==========================  ==================================================================
``[0, nf)``                 fixed at a time: ``t`` (register 0), the constants, and the values
                            that depend on ``t`` only (computed once per call, the ``tf`` of
                            :func:`program_time_factors`)
``[nf, nf + nb)``           ``s`` (register ``nf``) and the values of ``s`` alone that ``r``
                            needs: the *basis*, computed once per curve on the coarse grid
``[nf + nb, nf + nb + nm)``  the values of ``r`` that depend on both ``s`` and ``t``
``[nf + nb + nm, nreg)``     everything else the derivatives need
==========================  ==================================================================

``params`` layout (indices stored as floats; exact below 2^53)::

    params[H_*]            the header (sizes, and (offset, count) of each section)
    constants              values of registers 1 .. nc
    sections               TIME, GEOM (r, r_s, r_ss), VEL (r_t), BASIS (s-only part of r),
                           COARSE (the rest of r): one packed float per instruction
    outputs                4 n register numbers: r, r_s, r_ss, r_t of every coordinate

The registers of an evaluation are the time factors' array itself
(:func:`program_time_factors` makes all ``nreg`` of them, the fixed ones filled): a
point's evaluation writes only the registers from ``nf`` on, so it allocates nothing
and the per-point functions need no numba runtime (``_jit.PURE``). Each compiled batch
call makes its own array, so threads do not share it.

Non-finite values are not an error the machine can raise: the first evaluation whose
output is NaN or infinite sets ``params[H_FLAG] = 1`` (and it stays set), and the
kernel's Python side then hands the query to the numpy path, which raises
:class:`~curvefield.CurveEvaluationError` with the ``s`` and ``t`` where it happened.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import njit

__all__ = [
    "KIND_PROGRAM", "OPCODES", "UNARY", "HEADER", "H_N", "H_NREG", "H_FLAG", "H_NF", "H_NB", "H_NM", "H_CONST",
    "H_TIME", "H_GEOM", "H_VEL", "H_BASIS", "H_COARSE", "H_OUT", "SECTIONS", "program_time_factors",
    "program_evaluate", "program_velocity", "program_basis", "program_coarse", "pack", "MAX_REGISTERS",
]

KIND_PROGRAM = 6  # next to curves.KIND_* (0-5)

# ----- opcodes -----
OP_ADD, OP_SUB, OP_MUL, OP_DIV, OP_POW, OP_ATAN2 = 0, 1, 2, 3, 4, 5
OP_NEG, OP_SQR, OP_SQRT, OP_SIN, OP_COS, OP_TAN, OP_ASIN, OP_ACOS, OP_ATAN = 6, 7, 8, 9, 10, 11, 12, 13, 14
OP_SINH, OP_COSH, OP_TANH, OP_EXP, OP_LOG = 15, 16, 17, 18, 19

#: Opcode of each operation, by name (binary first, then the functions of one argument).
OPCODES = {
    "add": OP_ADD, "sub": OP_SUB, "mul": OP_MUL, "div": OP_DIV, "pow": OP_POW, "atan2": OP_ATAN2,
    "neg": OP_NEG, "sqr": OP_SQR, "sqrt": OP_SQRT, "sin": OP_SIN, "cos": OP_COS, "tan": OP_TAN,
    "asin": OP_ASIN, "acos": OP_ACOS, "atan": OP_ATAN, "sinh": OP_SINH, "cosh": OP_COSH, "tanh": OP_TANH,
    "exp": OP_EXP, "log": OP_LOG,
}
UNARY = frozenset(name for name, code in OPCODES.items() if code >= OP_NEG)

# ----- header -----
H_N = 0  # dimension n
H_NREG = 1  # registers
H_FLAG = 2  # 1.0 once an output was not finite (sticky)
H_NF = 3  # fixed registers (t, constants, t-only values); s is register nf
H_NB = 4  # basis registers (s and the s-only values r needs)
H_NM = 5  # registers of r that depend on s and t
H_CONST = 6  # (offset, count) of the constants: registers 1 .. count
H_TIME = 8  # (offset, count) of each section's instructions
H_GEOM = 10
H_VEL = 12
H_BASIS = 14
H_COARSE = 16
H_OUT = 18  # offset of the 4 n output registers
HEADER = 19
#: Section names and their header slots, in the order they are stored.
SECTIONS = (("time", H_TIME), ("geom", H_GEOM), ("vel", H_VEL), ("basis", H_BASIS), ("coarse", H_COARSE))

_OPTS = dict(cache=True, nogil=True, error_model="numpy")
_PURE = dict(_OPTS, _nrt=False)  # a per-point function: no numba runtime (see _jit)

MAX_REGISTERS = 1 << 16  # a register number takes 16 bits of a packed instruction
_BIG = 1.7976931348623157e308  # the largest float64: |v| <= _BIG exactly when v is finite


def pack(op: int, dst: int, a: int, b: int) -> float:
    """One instruction as a float64: ``op | dst << 5 | a << 21 | b << 37`` (exact, < 2^53)."""
    return float(op | dst << 5 | a << 21 | b << 37)


@njit(**_PURE)
def _apply(op, x, y):
    """``op(x, y)`` (``y`` unused by functions of one argument)."""
    if op == OP_MUL:
        return x * y
    if op == OP_ADD:
        return x + y
    if op == OP_SUB:
        return x - y
    if op == OP_DIV:
        return x / y
    if op == OP_SQR:
        return x * x
    if op == OP_NEG:
        return -x
    if op == OP_SIN:
        return math.sin(x)
    if op == OP_COS:
        return math.cos(x)
    if op == OP_POW:
        return x**y
    if op == OP_SQRT:
        return math.sqrt(x) if x >= 0.0 else math.nan
    if op == OP_EXP:
        return math.exp(x)
    if op == OP_LOG:
        if x > 0.0:
            return math.log(x)
        return -math.inf if x == 0.0 else math.nan
    if op == OP_TAN:
        return math.tan(x)
    if op == OP_ATAN2:
        return math.atan2(x, y)
    if op == OP_ATAN:
        return math.atan(x)
    if op == OP_ASIN:
        return math.asin(x) if -1.0 <= x <= 1.0 else math.nan
    if op == OP_ACOS:
        return math.acos(x) if -1.0 <= x <= 1.0 else math.nan
    if op == OP_SINH:
        return math.sinh(x)
    if op == OP_COSH:
        return math.cosh(x)
    if op == OP_TANH:
        return math.tanh(x)
    return math.nan  # unreachable for an assembled program


@njit(**_PURE)
def _run(params, slot, reg):
    """Run the section whose (offset, count) is at ``params[slot]`` on the registers ``reg``."""
    lo = int(params[slot])
    for k in range(lo, lo + int(params[slot + 1])):
        w = np.int64(params[k])
        reg[(w >> 5) & 0xFFFF] = _apply(w & 31, reg[(w >> 21) & 0xFFFF], reg[(w >> 37) & 0xFFFF])


@njit(**_OPTS)
def program_time_factors(params, t):
    """The registers at ``t``, ``(nreg,)``: the fixed ones (``nf``; ``tf[0] = t``) filled,
    the others scratch for :func:`program_evaluate` and :func:`program_velocity`."""
    tf = np.empty(int(params[H_NREG]))
    tf[0] = t
    c0 = int(params[H_CONST])
    for i in range(int(params[H_CONST + 1])):
        tf[1 + i] = params[c0 + i]
    _run(params, H_TIME, tf)
    return tf


@njit(**_PURE)
def _load(params, s, tf, reg):
    """The fixed registers from ``tf`` and ``s`` into ``reg``."""
    nf = int(params[H_NF])
    for i in range(nf):
        reg[i] = tf[i]
    reg[nf] = s


@njit(**_PURE)
def _geometry(params, reg, r, d1, d2):
    _run(params, H_GEOM, reg)
    n = r.shape[0]
    o = int(params[H_OUT])
    bad = False
    for j in range(n):
        a = reg[int(params[o + j])]
        b = reg[int(params[o + n + j])]
        c = reg[int(params[o + 2 * n + j])]
        r[j] = a
        d1[j] = b
        d2[j] = c
        bad |= not (abs(a) <= _BIG and abs(b) <= _BIG and abs(c) <= _BIG)
    if bad:
        params[H_FLAG] = 1.0


@njit(**_PURE)
def program_evaluate(params, s, tf, r, d1, d2):
    """``r``, ``dr/ds``, ``d2r/ds2`` at ``s`` into ``r, d1, d2 (n,)``, with ``tf`` the
    registers at ``t`` (:func:`program_time_factors`), whose scratch part it uses."""
    tf[int(params[H_NF])] = s
    _geometry(params, tf, r, d1, d2)


@njit(**_PURE)
def _rate(params, reg, out):
    _run(params, H_VEL, reg)
    n = out.shape[0]
    o = int(params[H_OUT]) + 3 * n
    bad = False
    for j in range(n):
        v = reg[int(params[o + j])]
        out[j] = v
        bad |= not abs(v) <= _BIG
    if bad:
        params[H_FLAG] = 1.0


@njit(**_PURE)
def program_velocity(params, s, tf, out):
    """``dr/dt`` at fixed ``s`` into ``out (n,)``; ``tf`` as in :func:`program_evaluate`."""
    tf[int(params[H_NF])] = s
    _rate(params, tf, out)


@njit(**_OPTS)
def program_basis(params, grid):
    """The basis registers at each coarse parameter, by rows: ``(nb, m)``, row 0 is ``s``.

    Computed once per curve with the machine itself, so that the coarse samples use
    the same arithmetic as :func:`program_evaluate`.
    """
    nf = int(params[H_NF])
    nb = int(params[H_NB])
    tf = program_time_factors(params, 0.0)  # the constants (the basis does not read t)
    m = grid.shape[0]
    out = np.empty((nb, m))
    reg = np.empty(int(params[H_NREG]))
    for k in range(m):
        _load(params, grid[k], tf, reg)
        _run(params, H_BASIS, reg)
        for j in range(nb):
            out[j, k] = reg[nf + j]
    return out


@njit(**_OPTS)
def _row(basis, V, q, nf, vb):
    """Register ``q`` (a basis or a V register) as a row of samples."""
    return basis[q - nf] if q < vb else V[q - vb]


@njit(**_OPTS)
def _column_op(op, x, A, out):
    """``out = op(x, A)`` for a scalar ``x`` and a row ``A``."""
    m = out.shape[0]
    if op == OP_MUL:
        for i in range(m):
            out[i] = x * A[i]
    elif op == OP_ADD:
        for i in range(m):
            out[i] = x + A[i]
    elif op == OP_SUB:
        for i in range(m):
            out[i] = x - A[i]
    else:
        for i in range(m):
            out[i] = _apply(op, x, A[i])


@njit(**_OPTS)
def _op_column(op, A, y, out):
    """``out = op(A, y)`` for a row ``A`` and a scalar ``y``."""
    m = out.shape[0]
    if op == OP_MUL:
        for i in range(m):
            out[i] = A[i] * y
    elif op == OP_ADD:
        for i in range(m):
            out[i] = A[i] + y
    elif op == OP_SUB:
        for i in range(m):
            out[i] = A[i] - y
    elif op == OP_DIV:
        for i in range(m):
            out[i] = A[i] / y
    else:
        for i in range(m):
            out[i] = _apply(op, A[i], y)


@njit(**_OPTS)
def _rows_op(op, A, B, out):
    """``out = op(A, B)`` for two rows (``B`` unused by functions of one argument)."""
    m = out.shape[0]
    if op == OP_MUL:
        for i in range(m):
            out[i] = A[i] * B[i]
    elif op == OP_ADD:
        for i in range(m):
            out[i] = A[i] + B[i]
    elif op == OP_SUB:
        for i in range(m):
            out[i] = A[i] - B[i]
    elif op == OP_NEG:
        for i in range(m):
            out[i] = -A[i]
    elif op == OP_SQR:
        for i in range(m):
            out[i] = A[i] * A[i]
    else:
        for i in range(m):
            out[i] = _apply(op, A[i], B[i])


@njit(**_OPTS)
def program_coarse(params, basis, tf, out):
    """Coarse samples ``r(grid, t)`` into ``out (m, n)`` from the basis ``(nb, m)`` at ``grid``.

    One instruction at a time over all samples (rows of ``m`` values): only the
    instructions that mix ``s`` and ``t`` are run here, a few per coordinate for most
    curves.
    """
    m, n = out.shape
    nf = int(params[H_NF])
    vb = nf + int(params[H_NB])  # the first register of V
    V = np.empty((max(1, int(params[H_NM])), m))
    lo = int(params[H_COARSE])
    for k in range(lo, lo + int(params[H_COARSE + 1])):
        w = np.int64(params[k])
        op = w & 31
        d = V[((w >> 5) & 0xFFFF) - vb]
        a = (w >> 21) & 0xFFFF
        b = (w >> 37) & 0xFFFF
        if a < nf:  # a mixed instruction reads at least one row
            _column_op(op, tf[a], _row(basis, V, b, nf, vb), d)
        elif b < nf:
            _op_column(op, _row(basis, V, a, nf, vb), tf[b], d)
        else:
            _rows_op(op, _row(basis, V, a, nf, vb), _row(basis, V, b, nf, vb), d)
    o = int(params[H_OUT])
    bad = False
    for j in range(n):
        q = int(params[o + j])
        if q < nf:  # a coordinate that does not depend on s
            v = tf[q]
            for i in range(m):
                out[i, j] = v
            bad |= not abs(v) <= _BIG
        else:
            A = _row(basis, V, q, nf, vb)
            for i in range(m):
                v = A[i]
                out[i, j] = v
                bad |= not abs(v) <= _BIG
    if bad:
        params[H_FLAG] = 1.0
