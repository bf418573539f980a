"""Formula curves on the compiled path: their program (:mod:`.program`) and their kernel.

:func:`assemble` turns the sympy expressions of a
:class:`~curvefield.curves.FormulaCurve` (``r``, ``dr/ds``, ``d2r/ds2``, ``dr/dt`` of
every coordinate) into the ``params`` array of ``KIND_PROGRAM``: common subexpressions
shared (``sympy.cse``, then identical operations merged), constants folded, and each
sum or product split by what its terms depend on, so that the part that depends on
``t`` alone is computed once per call and the part that depends on ``s`` alone once
per curve on the coarse grid. :func:`program_kernel` builds the
:class:`~curvefield._compiled.Kernel` around it.
"""

from __future__ import annotations

import numpy as np

from . import Kernel, _periods_array
from .program import (
    H_BASIS,
    H_COARSE,
    H_CONST,
    H_FLAG,
    H_GEOM,
    H_N,
    H_NB,
    H_NF,
    H_NM,
    H_NREG,
    H_OUT,
    H_TIME,
    H_VEL,
    HEADER,
    KIND_PROGRAM,
    MAX_REGISTERS,
    OPCODES,
    UNARY,
    pack,
)

__all__ = ["assemble", "program_kernel", "ProgramKernel", "Unsupported"]

# What a value depends on, as bits: S (on s), T (on t). Its class: FIXED (no s: t or constants),
# S_ONLY (s, not t) or MIXED (both).
S, T = 1, 2
FIXED, S_ONLY, MIXED = 0, 1, 2


def _class(dep: int) -> int:
    return FIXED if not dep & S else (MIXED if dep & T else S_ONLY)


class Unsupported(ValueError):
    """An expression the machine has no instruction for (the curve stays on the numpy path)."""


class _Graph:
    """Operations with their dependence class; identical ones are merged (hash-consing)."""

    def __init__(self):
        self.ops = []  # (name, a, b) or ("t",), ("s",), ("const", value)
        self.dep = []
        self.cls = []
        self._key = {}

    def _add(self, key, dep):
        i = self._key.get(key)
        if i is None:
            i = self._key[key] = len(self.ops)
            self.ops.append(key)
            self.dep.append(dep)
            self.cls.append(_class(dep))
        return i

    def leaf(self, which):
        return self._add((which,), T if which == "t" else S)

    def const(self, value: float):
        if not np.isfinite(value):
            raise Unsupported(f"a constant of the formula is not finite: {value!r}")
        return self._add(("const", float(value).hex()), 0)

    def op(self, name, a, b=None):
        b = a if b is None else b
        return self._add((name, a, b), self.dep[a] | self.dep[b])


class _Translator:
    """sympy expressions in ``s`` and ``t`` -> operations of a :class:`_Graph`."""

    def __init__(self, graph, s, t):
        import sympy

        self.sp = sympy
        self.g = graph
        self.memo = {s: graph.leaf("s"), t: graph.leaf("t")}
        self.funcs = {sympy.sin: "sin", sympy.cos: "cos", sympy.tan: "tan", sympy.asin: "asin",
                      sympy.acos: "acos", sympy.atan: "atan", sympy.sinh: "sinh", sympy.cosh: "cosh",
                      sympy.tanh: "tanh", sympy.exp: "exp", sympy.log: "log"}

    def value(self, expr):
        i = self.memo.get(expr)
        if i is None:
            i = self.memo[expr] = self._value(expr)
        return i

    def _number(self, expr) -> float:
        try:
            z = complex(self.sp.N(expr, 30))
        except (TypeError, ValueError, OverflowError) as exc:
            raise Unsupported(f"cannot evaluate the constant {expr}: {exc}") from None
        if z.imag != 0.0:
            raise Unsupported(f"the constant {expr} is not real")
        return z.real

    def _value(self, expr):
        sp, g = self.sp, self.g
        if not expr.free_symbols:
            return g.const(self._number(expr))
        if expr.is_Add:
            return self._sum(expr.args)
        if expr.is_Mul:
            return self._product(expr.args)
        if expr.is_Pow:
            base, ex = expr.args
            if ex.is_Number and ex < 0:
                return g.op("div", g.const(1.0), self._power(base, -ex))
            return self._power(base, ex)
        if isinstance(expr, sp.atan2):
            return g.op("atan2", self.value(expr.args[0]), self.value(expr.args[1]))
        name = self.funcs.get(type(expr))
        if name is not None and len(expr.args) == 1:
            return g.op(name, self.value(expr.args[0]))
        raise Unsupported(f"no instruction for {type(expr).__name__} in {expr}")

    def _power(self, base, ex):
        g = self.g
        b = self.value(base)
        if ex == 1:
            return b
        if ex == 2:
            return g.op("sqr", b)
        if ex == self.sp.Rational(1, 2):
            return g.op("sqrt", b)
        return g.op("pow", b, self.value(ex))

    def _split(self, ids):
        groups = ([], [], [])
        for i in ids:
            groups[self.g.cls[i]].append(i)
        return groups

    def _sum(self, args):
        """A sum, as (t-part) + (s-part) + the mixed terms; negative terms subtracted."""
        const = self.sp.Add(*[a for a in args if not a.free_symbols])
        terms = []  # (sign, id)
        if const != 0:
            v = self._number(const)
            terms.append((1.0 if v >= 0.0 else -1.0, self.g.const(abs(v))))
        for a in args:
            if not a.free_symbols:
                continue
            c, _ = a.as_coeff_Mul()
            if c.is_Number and c < 0:
                terms.append((-1.0, self.value(-a)))
            else:
                terms.append((1.0, self.value(a)))
        by_class = ([], [], [])
        for sign, i in terms:
            by_class[self.g.cls[i]].append((sign, i))
        parts = [self._chain_sum(grp) for grp in by_class if grp]
        sign, i = self._chain_sum(parts)
        return i if sign > 0 else self.g.op("neg", i)

    def _chain_sum(self, terms):
        """``(sign, id)`` of the sum of signed terms (sign -1: the sum is minus the value)."""
        pos = [i for s, i in terms if s > 0]
        neg = [i for s, i in terms if s < 0]
        g = self.g
        if not pos:  # -(a + b + ...)
            acc = neg[0]
            for i in neg[1:]:
                acc = g.op("add", acc, i)
            return -1.0, acc
        acc = pos[0]
        for i in pos[1:]:
            acc = g.op("add", acc, i)
        for i in neg:
            acc = g.op("sub", acc, i)
        return 1.0, acc

    def _product(self, args):
        """A product, as (t-part) * (s-part) * (mixed part), each a quotient num / den."""
        sp, g = self.sp, self.g
        const = sp.Mul(*[a for a in args if not a.free_symbols])
        nums, dens = [], []
        for a in args:
            if not a.free_symbols:
                continue
            if a.is_Pow and a.args[1].is_Number and a.args[1] < 0:
                dens.append(self._power(a.args[0], -a.args[1]))
            else:
                nums.append(self.value(a))
        c = self._number(const)
        N, D = self._split(nums), self._split(dens)
        parts = []
        for k in (FIXED, S_ONLY, MIXED):
            num = N[k]
            if k == FIXED and c != 1.0 and not (c == -1.0 and (nums or dens)):
                num = [g.const(c)] + num
            if not num and not D[k]:
                continue
            acc = self._chain(num, "mul") if num else None
            den = self._chain(D[k], "mul") if D[k] else None
            if den is not None:
                acc = g.op("div", acc if acc is not None else g.const(1.0), den)
            parts.append(acc)
        out = self._chain(parts, "mul")
        return g.op("neg", out) if c == -1.0 and (nums or dens) else out

    def _chain(self, ids, name):
        acc = ids[0]
        for i in ids[1:]:
            acc = self.g.op(name, acc, i)
        return acc


def _needed(graph, roots):
    seen = set()
    stack = list(roots)
    while stack:
        i = stack.pop()
        if i in seen:
            continue
        seen.add(i)
        op = graph.ops[i]
        if len(op) == 3:
            stack.extend((op[1], op[2]))
    return seen


def assemble(exprs, s, t, static=False) -> np.ndarray:
    """The ``params`` array of ``KIND_PROGRAM`` for sympy expressions ``exprs``.

    Two programs are assembled, with and without ``sympy.cse`` before the merging of
    identical operations (cse shares more across the derivatives, but it can join
    factors of ``s`` and of ``t`` that the coarse stage wants apart), and the cheaper
    one is kept: an instruction of the coarse stage runs on every sample (``m``) at
    each call of a moving curve, the others a few times per point.

    Parameters
    ----------
    exprs : mapping
        ``'r'``, ``'r_s'``, ``'r_ss'``, ``'r_t'``: sequences of ``n`` expressions in ``s`` and ``t``.
    s, t : sympy.Symbol
    static : bool
        The curve does not move (its coarse samples are computed once, by numpy).

    Raises
    ------
    Unsupported
        If an expression holds an operation the machine has no instruction for.
    """
    from sympy.core.parameters import distribute

    best = None
    for use_cse in (True, False):
        with distribute(False):  # keep c*(t - t0) as written (curves.formula._as_written)
            params = _assemble(exprs, s, t, use_cse)
        cost = int(params[H_GEOM + 1] + params[H_VEL + 1]) + (0 if static else 8 * int(params[H_COARSE + 1]))
        if best is None or cost < best[0]:
            best = (cost, params)
    return best[1]


def _assemble(exprs, s, t, use_cse):
    import sympy

    keys = ("r", "r_s", "r_ss", "r_t")
    n = len(exprs["r"])
    flat = [e for k in keys for e in exprs[k]]
    replacements, reduced = sympy.cse(flat) if use_cse else ([], flat)
    g = _Graph()
    tr = _Translator(g, s, t)
    for sym, e in replacements:
        tr.memo[sym] = tr.value(e)
    out = [tr.value(e) for e in reduced]
    r_ids, geom_ids, vel_ids = out[:n], out[:3 * n], out[3 * n:]
    need_r = _needed(g, r_ids)
    need_geom = _needed(g, geom_ids)
    need_vel = _needed(g, vel_ids)
    need = need_geom | need_vel
    s_id = tr.memo[s]
    t_id = tr.memo[t]
    need.add(s_id)
    need_r.add(s_id)

    def is_op(i):
        return len(g.ops[i]) == 3

    order = sorted(need)  # creation order is an order of evaluation
    consts = [i for i in order if g.ops[i][0] == "const"]
    fixed_ops = [i for i in order if is_op(i) and g.cls[i] == FIXED]
    basis_ops = [i for i in order if is_op(i) and g.cls[i] == S_ONLY and i in need_r]
    mixed_r = [i for i in order if is_op(i) and g.cls[i] == MIXED and i in need_r]
    rest = [i for i in order if is_op(i) and g.cls[i] != FIXED and i not in need_r]
    numbering = [t_id] + consts + fixed_ops + [s_id] + basis_ops + mixed_r + rest
    reg = {i: k for k, i in enumerate(numbering)}
    nreg = len(numbering)
    if nreg > MAX_REGISTERS:
        raise Unsupported(f"the program needs {nreg} registers, more than {MAX_REGISTERS}")
    nf = 1 + len(consts) + len(fixed_ops)

    def code(ids):
        words = []
        for i in ids:
            name, a, b = g.ops[i]
            words.append(pack(OPCODES[name], reg[i], reg[a], reg[a] if name in UNARY else reg[b]))
        return np.array(words, dtype=np.float64)

    sections = [
        (H_TIME, code(fixed_ops)),
        (H_GEOM, code([i for i in order if is_op(i) and g.cls[i] != FIXED and i in need_geom])),
        (H_VEL, code([i for i in order if is_op(i) and g.cls[i] != FIXED and i in need_vel])),
        (H_BASIS, code(basis_ops)),
        (H_COARSE, code(mixed_r)),
    ]
    const_values = np.array([float.fromhex(g.ops[i][1]) for i in consts], dtype=np.float64)
    outputs = np.array([reg[i] for i in out], dtype=np.float64)
    header = np.zeros(HEADER)
    header[H_N] = n
    header[H_NREG] = nreg
    header[H_FLAG] = 0.0
    header[H_NF] = nf
    header[H_NB] = 1 + len(basis_ops)
    header[H_NM] = len(mixed_r)
    pieces = [header]
    offset = HEADER
    header[H_CONST], header[H_CONST + 1] = offset, len(consts)
    pieces.append(const_values)
    offset += len(consts)
    for slot, arr in sections:
        header[slot], header[slot + 1] = offset, arr.shape[0]
        pieces.append(arr)
        offset += arr.shape[0]
    header[H_OUT] = offset
    pieces.append(outputs)
    return np.ascontiguousarray(np.concatenate(pieces))


class ProgramKernel(Kernel):
    """The kernel of a formula curve: :class:`Kernel`, and the numpy path once a value was not finite.

    The machine cannot raise: when an output was NaN or infinite it sets a flag in its
    ``params`` (see :mod:`.program`). The flag stays set, and from then on, as for the
    call that set it, :meth:`project` returns None and :meth:`evaluate` returns
    ``(None, status)``, which send the query to the numpy path: that path
    raises :class:`~curvefield.CurveEvaluationError` where the formula is not finite,
    and gives the numpy values where it is (a derivative the numpy path did not need).
    """

    __slots__ = ()

    @property
    def failed(self) -> bool:
        """Whether the machine has met a value that is not finite."""
        return self.params[H_FLAG] != 0.0

    def project(self, X, t, *args, **kwargs):
        if not self.failed:
            out = super().project(X, t, *args, **kwargs)
            if not self.failed:
                return out
        return None  # the numpy engine answers (curvefield.projection.project)

    def evaluate(self, *args, **kwargs):
        if not self.failed:
            out, status = super().evaluate(*args, **kwargs)
            if not self.failed:
                return out, status
        return None, STATUS_NUMPY

    def psi(self, *args, **kwargs):
        if not self.failed:
            out, status = super().psi(*args, **kwargs)
            if not self.failed:
                return out, status
        return None, STATUS_NUMPY


STATUS_NUMPY = 1 << 8  # a status bit: the numpy path must decide


def program_kernel(curve, t, index=None):
    """The :class:`ProgramKernel` of a FormulaCurve, or None if it cannot be assembled."""
    from ..curves.coarse import coarse_geometry as _coarse_geometry
    from ..curves.formula import _symbols
    from .program import program_basis

    s_sym, t_sym = _symbols()
    try:
        params = assemble(curve.expressions, s_sym, t_sym, curve.is_static)
    except Unsupported:
        return None
    if curve.is_static:
        grid, pts, spacing, scale = _coarse_geometry(curve, t)
        dynamic = False
    else:
        grid = curve._grid()
        pts = program_basis(params, grid)  # what r needs of s alone, on the grid, by rows (nb, m)
        spacing = scale = 0.0  # computed at each t by the kernel
        dynamic = True
    k = ProgramKernel(kind=KIND_PROGRAM, closed=curve.closed, dynamic=dynamic, static=curve.is_static,
                      params=params, knots=np.zeros(0), coef=np.zeros((4, 0, curve.dim)), offset=np.zeros(curve.dim),
                      grid=grid, pts=pts, periods=_periods_array(curve), s_range=curve.s_range, spacing=spacing,
                      scale=scale, t=None, supports_field=True, index=index)
    return k
