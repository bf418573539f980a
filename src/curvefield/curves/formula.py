"""Curves written as text: one formula of ``s`` and ``t`` per coordinate (Sec. II).

``from_formulas(["6*cos(s)", "3*sin(2*s)", "5 + sin(s)"])`` is the figure-eight of
eq. (54). The text is parsed safely: Python's :mod:`ast` reads it and a walk over the
tree allows only numbers, the names ``s``, ``t``, ``pi``, ``e`` and the caller's
``params``, the operators ``+ - * / **`` and calls of the smooth functions in
:data:`FUNCTIONS`; the sympy expression is built from the tree (no ``eval`` and no
sympy parser, which would ``eval`` the text). The exact derivatives ``dr/ds``,
``d2r/ds2``, ``dr/dt`` and ``d2r/(ds dt)`` (Assumption 2) are taken by sympy; the
numpy functions are generated from them (sympy's code printer, with common
subexpressions shared). The compiled kernels evaluate the same expressions with one
interpreter compiled once (:mod:`curvefield._compiled.program`).

Numbers in the text and the values of ``params`` enter the expressions exactly (as
the rationals equal to the float64 values) and the generated code with 30 digits, so
the code computes with the very float64 values that were written.

sympy is an optional dependency (``pip install curvefield[formula]``), imported when a
formula is first parsed.
"""

from __future__ import annotations

import ast
import keyword
import math
import numbers
import os
from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np

from .._validate import as_bool, as_int, as_time
from .parametric import ParametricCurve

if TYPE_CHECKING:
    import sympy

__all__ = ["FormulaError", "FormulaCurve", "from_formulas", "parse", "FUNCTIONS", "NAMES", "MAX_LENGTH",
           "MAX_NODES", "MAX_DEPTH"]

#: The functions a formula may call, with their number of arguments.
FUNCTIONS = {
    "sin": 1, "cos": 1, "tan": 1, "asin": 1, "acos": 1, "atan": 1, "atan2": 2,
    "sinh": 1, "cosh": 1, "tanh": 1, "exp": 1, "log": 1, "sqrt": 1,
}
#: Functions refused because the field needs ``r`` twice differentiable in ``s`` (Assumption 2).
NOT_SMOOTH = ("abs", "floor", "ceil", "round", "min", "max", "sign", "mod", "fmod", "trunc")
#: The names every formula knows (besides the functions and the params).
NAMES = ("s", "t", "pi", "e")

MAX_LENGTH = 4000  # characters of one formula
MAX_NODES = 600  # syntax-tree nodes of one formula
MAX_DEPTH = 48  # nesting of one formula
_MAX_LITERAL = 2.0**1000  # numbers beyond are refused: products of a few would overflow float64
_MAX_EXACT_POWER = 64  # a**k with k a larger integer is taken in floating point, not exactly

_OPERATORS = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Pow: "**"}
_REFUSED_OPERATORS = {ast.FloorDiv: "//", ast.Mod: "%", ast.MatMult: "@", ast.BitAnd: "&", ast.BitOr: "|",
                      ast.BitXor: "^", ast.LShift: "<<", ast.RShift: ">>"}
_CONSTRUCTS = {"IfExp": "conditional expressions", "Lambda": "lambdas", "List": "lists", "Tuple": "tuples",
               "Dict": "dicts", "Set": "sets", "JoinedStr": "f-strings", "BoolOp": "'and'/'or'",
               "NamedExpr": "assignments", "ListComp": "comprehensions", "GeneratorExp": "comprehensions",
               "SetComp": "comprehensions", "DictComp": "comprehensions", "Starred": "*arguments",
               "Await": "await expressions", "Yield": "yield expressions", "Slice": "slices"}


class FormulaError(ValueError):
    """A formula that cannot be read: bad syntax, a name, function or construct not allowed.

    Attributes
    ----------
    coordinate : str or None
        The coordinate (``'x'``, ``'r[2]'``, ...) or field (``'s_range[1]'``) the formula is for.
    text : str or None
        The formula.
    column : int or None
        1-based column of the offending term in ``text``.
    term : str or None
        The offending term, as written.
    line, path : int or None, str or None
        Where the formula comes from, for a curve file.
    reason : str
        What is wrong, without the location.
    """

    def __init__(self, reason: str, *, coordinate: str | None = None, text: str | None = None,
                 column: int | None = None, term: str | None = None, line: int | None = None,
                 path: str | os.PathLike[str] | None = None) -> None:
        self.reason, self.coordinate, self.text = reason, coordinate, text
        self.column, self.term, self.line, self.path = column, term, line, path
        super().__init__(self._message())

    def _message(self) -> str:
        where = []
        if self.path is not None:
            where.append(f"{self.path}, line {self.line}" if self.line is not None else str(self.path))
        elif self.line is not None:
            where.append(f"line {self.line}")
        if self.coordinate is not None:
            where.append(f"formula for {self.coordinate}")
        head = ": ".join(where + [self.reason])
        if self.term is not None and self.column is not None:
            head += f" (term {self.term!r} at column {self.column})"
        elif self.column is not None:
            head += f" (at column {self.column})"
        if self.text is not None and self.column is not None:
            head += f"\n    {self.text}\n    {' ' * (self.column - 1)}^"
        return head

    def located(self, *, line: int | None = None, path: str | os.PathLike[str] | None = None,
                coordinate: str | None = None) -> FormulaError:
        """The same error with a file location (and coordinate) filled in."""
        return FormulaError(self.reason, coordinate=coordinate if coordinate is not None else self.coordinate,
                            text=self.text, column=self.column, term=self.term,
                            line=line if line is not None else self.line, path=path if path is not None else self.path)


def _sympy():
    try:
        import sympy
    except ImportError:  # pragma: no cover - exercised only without sympy
        raise ImportError("formula curves need sympy: pip install curvefield[formula]") from None
    return sympy


def _as_written():
    """sympy's context in which a number times a sum stays as written: ``3*(t - t0)``.

    By default sympy distributes it, ``3*t - 5100000000`` for ``t0 = 1.7e9``, and at a
    robot's clock ``3*t`` rounds to 1e-6 s where ``t - t0`` is exact: the curve's phase,
    and the time differences of the field, would be noise. Expressions are built, and
    their derivatives taken, in this context.
    """
    _sympy()
    from sympy.core.parameters import distribute

    return distribute(False)


# --------------------------------------------------------------------------------------
# Parsing: text -> syntax tree -> sympy expression
# --------------------------------------------------------------------------------------

def _exact(value):
    """The Integer equal to an int, or the rational equal to a float64 (exactly)."""
    sp = _sympy()
    if isinstance(value, numbers.Integral):
        return sp.Integer(int(value))
    value = float(value)
    if value.is_integer():
        return sp.Integer(int(value))
    return sp.Rational(value)


class _Reader:
    """Walks the syntax tree of one formula and builds its sympy expression."""

    def __init__(self, text: str, names: Mapping[str, Any], allow_st: bool, coordinate: str | None) -> None:
        self.text, self.names, self.allow_st, self.coordinate = text, names, allow_st, coordinate
        self.nodes = 0
        self.sp = _sympy()

    def error(self, reason, node=None, column=None):
        term = None
        if node is not None:
            term = ast.get_source_segment(self.text, node)
            column = self._column(node.col_offset)
        raise FormulaError(reason, coordinate=self.coordinate, text=self.text, column=column, term=term)

    def _column(self, byte_offset: int) -> int:
        # ast offsets count UTF-8 bytes
        return len(self.text.encode("utf-8")[:byte_offset].decode("utf-8", errors="replace")) + 1

    def read(self):
        try:
            tree = ast.parse(self.text, mode="eval")
        except SyntaxError as exc:
            column = exc.offset if exc.offset is not None and exc.lineno in (None, 1) else None
            if column is not None:
                column = self._column(column - 1)
            self.error(f"syntax error: {exc.msg}", column=column)
        except (ValueError, RecursionError, MemoryError) as exc:  # e.g. a NUL character, absurd nesting
            self.error(f"cannot be read: {exc}")
        return self.visit(tree.body, 0)

    def _checked(self, value, node):
        """``value``, after checking that a constant is a finite real number."""
        sp = self.sp
        if value.has(sp.zoo, sp.oo, -sp.oo, sp.nan):
            self.error("division by zero or an infinite value", node)
        if not value.free_symbols and not value.is_Rational:
            try:
                z = complex(sp.N(value, 20))
            except (TypeError, ValueError, OverflowError):
                self.error("this constant is not a real number", node)
            if z.imag != 0.0 or not math.isfinite(z.real):
                self.error("this constant is not a finite real number", node)
        elif value.has(sp.I):
            self.error("this term is not real", node)
        return value

    def visit(self, node, depth):
        self.nodes += 1
        if self.nodes > MAX_NODES:
            self.error(f"the formula is too long (more than {MAX_NODES} terms)", node)
        if depth > MAX_DEPTH:
            self.error(f"the formula is nested too deeply (more than {MAX_DEPTH} levels)", node)
        if isinstance(node, ast.Constant):
            v = node.value
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                what = "strings" if isinstance(v, (str, bytes)) else f"{type(v).__name__} values"
                self.error(f"{what} are not allowed: only real numbers", node)
            if not math.isfinite(v) or abs(v) > _MAX_LITERAL:
                self.error("this number is out of range", node)
            return _exact(v)
        if isinstance(node, ast.Name):
            name = node.id
            if name in self.names:
                value = self.names[name]
                if not self.allow_st and name in ("s", "t"):
                    self.error(f"'{name}' is not allowed here: this value must be a constant", node)
                return value
            if name in FUNCTIONS or name in NOT_SMOOTH:
                self.error(f"'{name}' is a function: call it, as in {name}(s)", node)
            known = ", ".join(n for n in self.names if self.allow_st or n not in ("s", "t"))
            self.error(f"unknown name {name!r}; the known names are {known}", node)
        if isinstance(node, ast.UnaryOp):
            if isinstance(node.op, ast.USub):
                return -self.visit(node.operand, depth + 1)
            if isinstance(node.op, ast.UAdd):
                return self.visit(node.operand, depth + 1)
            self.error("only the unary operators + and - are allowed", node)
        if isinstance(node, ast.BinOp):
            return self._binary(node, depth)
        if isinstance(node, ast.Call):
            return self._call(node, depth)
        if isinstance(node, ast.Attribute):
            self.error(f"attributes such as '.{node.attr}' are not allowed", node)
        if isinstance(node, ast.Subscript):
            self.error("indexing with [...] is not allowed", node)
        if isinstance(node, ast.Compare):
            self.error("comparisons are not allowed", node)
        what = _CONSTRUCTS.get(type(node).__name__, f"{type(node).__name__} expressions")
        self.error(f"{what} are not allowed: a formula holds numbers, {', '.join(NAMES)}, the params, "
                   "+ - * / ** and calls of " + ", ".join(FUNCTIONS), node)

    def _binary(self, node, depth):
        """A chain ``a + b - c + ...`` (or ``a * b / c ...``), walked along its left spine
        without recursion: a long sum is not a deep formula."""
        group = (ast.Add, ast.Sub) if isinstance(node.op, (ast.Add, ast.Sub)) else (ast.Mult, ast.Div)
        spine = [node]
        while isinstance(spine[-1].left, ast.BinOp) and isinstance(spine[-1].left.op, group):
            spine.append(spine[-1].left)
            self.nodes += 1
            if self.nodes > MAX_NODES:
                self.error(f"the formula is too long (more than {MAX_NODES} terms)", spine[-1])
        acc = None
        for n in reversed(spine):
            op = type(n.op)
            if op in _REFUSED_OPERATORS:
                self.error(f"the operator {_REFUSED_OPERATORS[op]!r} is not allowed: use + - * / **", n)
            if acc is None:
                acc = self.visit(n.left, depth + 1)
            b = self.visit(n.right, depth + 1)
            if op is ast.Add:
                acc = acc + b
            elif op is ast.Sub:
                acc = acc - b
            elif op is ast.Mult:
                acc = acc * b
            elif op is ast.Div:
                if b == 0:
                    self.error("division by zero", n)
                acc = acc / b
            else:
                acc = self._power(acc, b, n)
            acc = self._checked(acc, n)
        return acc

    def _power(self, a, b, node):
        sp = self.sp
        if not a.free_symbols and not b.free_symbols:
            # Two constants: in floating point, so that 10**10**10 cannot run for ever.
            try:
                v = float(sp.N(a, 20)) ** float(sp.N(b, 20))
            except (OverflowError, ZeroDivisionError):
                self.error("this power overflows, or divides by zero", node)
            except TypeError:
                self.error("this power is not a real number", node)
            if isinstance(v, complex) or not math.isfinite(v):
                self.error("this power is not a finite real number", node)
            return _exact(v)
        if b.is_Integer and abs(int(b)) > _MAX_EXACT_POWER:
            b = sp.Float(float(b))  # keep sympy from expanding huge exact powers
        if a == 0 and (b.is_negative or b == 0):
            self.error("0 to a power <= 0", node)
        return a**b

    def _call(self, node, depth):
        sp = self.sp
        func = node.func
        if not isinstance(func, ast.Name):
            self.error("only calls of the functions " + ", ".join(FUNCTIONS) + " are allowed", node)
        name = func.id
        if name in NOT_SMOOTH:
            self.error(f"the function {name!r} is not allowed: it is not smooth, and the field needs r twice "
                       "differentiable in s (Assumption 2)", node)
        if name not in FUNCTIONS:
            self.error(f"unknown function {name!r}; the functions are " + ", ".join(FUNCTIONS), node)
        if node.keywords:
            self.error("keyword arguments are not allowed", node)
        if any(isinstance(a, ast.Starred) for a in node.args):
            self.error("*arguments are not allowed", node)
        want = FUNCTIONS[name]
        if len(node.args) != want:
            self.error(f"{name} takes {want} argument{'s' if want > 1 else ''}, got {len(node.args)}", node)
        args = [self.visit(a, depth + 1) for a in node.args]
        f = {"asin": sp.asin, "acos": sp.acos, "atan": sp.atan, "atan2": sp.atan2}.get(name) or getattr(sp, name)
        if name == "atan2" and args[0] == 0 and args[1] == 0:
            self.error("atan2(0, 0) is undefined", node)
        return self._checked(f(*args), node)


def _symbols():
    sp = _sympy()
    return sp.Symbol("s"), sp.Symbol("t")


def _names(params: Mapping[str, float]) -> dict[str, Any]:
    sp = _sympy()
    s, t = _symbols()
    names = {"s": s, "t": t, "pi": sp.pi, "e": sp.E}
    for key, value in params.items():
        names[key] = _exact(value)
    return names


def parse(text: str, *, params: Mapping[str, float] | None = None, coordinate: str | None = None,
          constant: bool = False) -> sympy.Expr:
    """The sympy expression of one formula (the symbols ``s`` and ``t``; params substituted).

    Parameters
    ----------
    text : str
    params : mapping, optional
        Named constants.
    coordinate : str, optional
        Named in error messages.
    constant : bool
        Refuse ``s`` and ``t`` (a constant such as an end of ``s_range``).

    Raises
    ------
    FormulaError
        Naming the coordinate, the offending term and its column.

    Examples
    --------
    >>> parse("c*cos(2*s) + t", params={"c": 0.5})
    t + cos(2*s)/2
    >>> parse("3*(t - t0)", params={"t0": 1.7e9})  # as written (exact at a robot's clock)
    3*(t - 1700000000)
    """
    if not isinstance(text, str):
        raise TypeError(f"the formula for {coordinate or 'a coordinate'} must be a string, got {type(text).__name__}")
    p = _params(params)
    flat = text.replace("\r", " ").replace("\n", " ").replace("\t", " ")
    if not flat.strip():
        raise FormulaError("the formula is empty", coordinate=coordinate, text=text)
    if len(flat) > MAX_LENGTH:
        raise FormulaError(f"the formula is too long ({len(flat)} characters, at most {MAX_LENGTH})",
                           coordinate=coordinate)
    try:
        with _as_written():
            return _Reader(flat, _names(p), not constant, coordinate).read()
    except RecursionError:
        raise FormulaError("the formula is nested too deeply", coordinate=coordinate, text=flat) from None


def _params(params: Mapping[str, float] | None) -> dict[str, float]:
    """Validated params: identifiers that shadow nothing, mapped to finite floats."""
    if params is None:
        return {}
    if not isinstance(params, Mapping):
        raise TypeError(f"params must be a mapping of names to numbers, got {type(params).__name__}")
    out = {}
    reserved = set(NAMES) | set(FUNCTIONS) | set(NOT_SMOOTH)
    for key, value in params.items():
        if not isinstance(key, str) or not key.isidentifier() or keyword.iskeyword(key):
            raise ValueError(f"params: {key!r} is not a valid name (letters, digits and _, not a Python keyword)")
        if key in reserved:
            raise ValueError(f"params: {key!r} is reserved (s, t, pi, e and the function names cannot be params)")
        if key.startswith("__"):
            raise ValueError(f"params: {key!r} is not allowed (names starting with __ are reserved)")
        out[key] = as_time(value, f"params[{key!r}]")
    return out


# --------------------------------------------------------------------------------------
# The curve
# --------------------------------------------------------------------------------------

_EXACT_LIMIT = 2**53


def _numeric_constants(expr, memo):
    """``expr`` with its constant subexpressions (``sqrt(2) pi``, ``1/10``) as 30-digit floats,
    except small exact rationals (``3/2``): code printed from it then holds only numbers
    that float64 arithmetic reads exactly (no huge integers, no symbolic constants)."""
    out = memo.get(expr)
    if out is not None:
        return out
    sp = _sympy()
    if not expr.free_symbols:
        if expr.is_Rational and abs(expr.p) < _EXACT_LIMIT and expr.q < _EXACT_LIMIT:
            out = expr
        else:
            out = sp.Float(sp.N(expr, 30), 30)
    elif expr.is_Atom:
        out = expr
    else:
        out = expr.func(*[_numeric_constants(a, memo) for a in expr.args])
    memo[expr] = out
    return out


def _numpy_function(exprs):
    """``f(s, t) -> (m, n)`` for expressions in ``s`` and ``t``: generated by sympy's printer."""
    sp = _sympy()
    s, t = _symbols()
    f = sp.lambdify((s, t), list(exprs), modules="numpy", cse=True)
    n = len(exprs)

    def evaluate(si, ti):
        with np.errstate(all="ignore"):  # a value out of the formula's domain: NaN, reported by the curve
            vals = f(si, ti)
        out = np.empty((si.shape[0], n))
        for j, v in enumerate(vals):
            out[:, j] = v
        return out

    return evaluate


class FormulaCurve(ParametricCurve):
    """A :class:`~curvefield.curves.ParametricCurve` given by formulas; build it with :func:`from_formulas`.

    It pickles as its text (and is rebuilt from it), so it can be sent to worker processes.

    Attributes
    ----------
    coordinates : tuple of str
        Names of the coordinates (``('x', 'y', 'z')``, or ``('r[0]', ...)`` for a list).
    formulas : tuple of str
        The formulas as written.
    params : mapping
        The named constants (read-only).
    name : str or None
    expressions : dict of tuple
        The sympy expressions in the symbols ``s`` and ``t``: ``'r'``, ``'r_s'``,
        ``'r_ss'``, ``'r_t'``, ``'r_st'`` (``r``, ``dr/ds``, ``d2r/ds2``, ``dr/dt``,
        ``d2r/(ds dt)``), one entry per coordinate.
    """

    def __init__(self, coordinates: Sequence[str], formulas: Sequence[str], params: Mapping[str, float],
                 exprs: Mapping[str, Sequence[sympy.Expr]], *, s_range: tuple[float, float], closed: bool,
                 periods: Sequence[float | None] | None, samples: int, name: str | None) -> None:
        self.coordinates = tuple(coordinates)
        self.formulas = tuple(formulas)
        self.params = MappingProxyType(dict(params))
        self.name = name
        self.expressions = MappingProxyType({k: tuple(v) for k, v in exprs.items()})
        static = not any(e.free_symbols & {_symbols()[1]} for e in exprs["r"])
        self._f_st = None if static else _numpy_function(exprs["r_st"])
        super().__init__(
            _numpy_function(exprs["r"]), s_range, closed,
            dr_ds=_numpy_function(exprs["r_s"]),
            dr_dt=None if static else _numpy_function(exprs["r_t"]),
            periods=periods, d2r_ds2=_numpy_function(exprs["r_ss"]), samples=samples, static=static,
        )
        self._kernel_spec = ("program", ())  # compiled by curvefield._compiled.formulas

    def __reduce__(self):
        # rebuilt from its text (the numpy functions are generated code, not picklable)
        default = all(c == f"r[{i}]" for i, c in enumerate(self.coordinates))
        coords = list(self.formulas) if default else dict(zip(self.coordinates, self.formulas))
        return (_rebuild, (coords, dict(self.params), self.closed, self.s_range, self.periods, self.name,
                           self.samples))

    def _r_dst(self, s, t):
        if self.is_static:
            return np.zeros((s.shape[0], self.dim))
        return self._check(self._f_st(s, t), s, t, "d2r/dsdt")

    def __repr__(self) -> str:
        kind = "closed" if self.closed else "open"
        motion = "static" if self.is_static else "time-varying"
        label = f"{self.name!r}, " if self.name else ""
        return f"FormulaCurve({label}n={self.dim}, {kind}, {motion}, s_range={self.s_range})"


def _rebuild(coords, params, closed, s_range, periods, name, samples):
    return build(coords, params=params, closed=closed, s_range=s_range, periods=periods, name=name, samples=samples)


def _coordinates(coords: Sequence[str] | Mapping[str, str]) -> tuple[list[str], list[str]]:
    """(names, texts) of the coordinates, from a sequence or a mapping of formulas."""
    if isinstance(coords, Mapping):
        names = [str(k) for k in coords]
        texts = list(coords.values())
    elif isinstance(coords, Sequence) and not isinstance(coords, (str, bytes)):
        texts = list(coords)
        names = [f"r[{i}]" for i in range(len(texts))]
    else:
        raise TypeError("coords must be a sequence of formulas or a mapping of coordinate names to formulas, got "
                        f"{type(coords).__name__}")
    if len(texts) < 2:
        raise ValueError(f"coords must hold at least 2 formulas (a curve in R^n, n >= 2), got {len(texts)}")
    for name, text in zip(names, texts):
        if not isinstance(text, str):
            raise TypeError(f"the formula for {name} must be a string, got {type(text).__name__}")
    return names, texts


def _constant(value: float | str, params: Mapping[str, float], what: str,
              where: Mapping[str, Mapping[str, Any]]) -> float:
    """A number, or a constant formula such as ``'2*pi'``, as a float."""
    if isinstance(value, str):
        try:
            expr = parse(value, params=params, coordinate=what, constant=True)
        except FormulaError as exc:
            raise exc.located(**where.get(what, {})) from None
        return float(_sympy().N(expr, 20))
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        return as_time(value, what)
    raise TypeError(f"{what} must be a number or a constant formula such as '2*pi', got {type(value).__name__}")


def build(coords: Sequence[str] | Mapping[str, str], *, params: Mapping[str, float] | None = None,
          closed: bool = True, s_range: Sequence[float | str] = (0.0, 2.0 * math.pi),
          periods: Sequence[float | str | None] | None = None, name: str | None = None, samples: int = 1024,
          where: Mapping[str, Mapping[str, Any]] | None = None) -> FormulaCurve:
    """:func:`from_formulas` with ``where``: a map from coordinate name (or ``'s_range[i]'``,
    ``'periods[i]'``) to ``dict(line=..., path=...)``, filled into error messages."""
    where = where or {}
    p = _params(params)
    names, texts = _coordinates(coords)
    closed = as_bool(closed, "closed")
    samples = as_int(samples, "samples", minimum=8)
    if name is not None and not isinstance(name, str):
        raise TypeError(f"name must be a string or None, got {type(name).__name__}")
    if isinstance(s_range, (str, bytes)) or not isinstance(s_range, Sequence) or len(s_range) != 2:
        raise ValueError(f"s_range must be a pair (s0, s1), got {s_range!r}")
    lo, hi = (_constant(v, p, f"s_range[{i}]", where) for i, v in enumerate(s_range))
    if not lo < hi:
        raise ValueError(f"s_range must be (s0, s1) with s0 < s1, got ({lo!r}, {hi!r})")
    wraps: list[float | None] | None = None
    if periods is not None:
        if isinstance(periods, (str, bytes)) or not isinstance(periods, Sequence):
            raise TypeError(f"periods must be None or a sequence of {len(names)} periods or None")
        wraps = [None if v is None else _constant(v, p, f"periods[{i}]", where) for i, v in enumerate(periods)]

    sp = _sympy()
    s, t = _symbols()
    r = []
    for cname, text in zip(names, texts):
        try:
            r.append(parse(text, params=p, coordinate=cname))
        except FormulaError as exc:
            raise exc.located(**where.get(cname, {})) from None
    with _as_written():  # the derivatives and the generated code keep c*(t - t0) grouped
        exprs = {"r": r, "r_s": [sp.diff(e, s) for e in r]}
        exprs["r_ss"] = [sp.diff(e, s) for e in exprs["r_s"]]
        exprs["r_t"] = [sp.diff(e, t) for e in r]
        exprs["r_st"] = [sp.diff(e, s) for e in exprs["r_t"]]
        memo: dict[sympy.Expr, sympy.Expr] = {}
        exprs = {k: [_numeric_constants(e, memo) for e in v] for k, v in exprs.items()}
        return FormulaCurve(names, texts, p, exprs, s_range=(lo, hi), closed=closed, periods=wraps,
                            samples=samples, name=name)


def from_formulas(coords: Sequence[str] | Mapping[str, str], *, params: Mapping[str, float] | None = None,
                  closed: bool = True, s_range: Sequence[float | str] = (0.0, 2.0 * math.pi),
                  periods: Sequence[float | str | None] | None = None, name: str | None = None,
                  samples: int = 1024) -> FormulaCurve:
    """A curve ``r(s, t)`` from one formula per coordinate (Sec. II), with exact derivatives.

    Parameters
    ----------
    coords : sequence of str, or mapping of str to str
        The formulas of ``r_1(s, t), ..., r_n(s, t)`` (``n >= 2``), in a list, or in a
        mapping from coordinate names (``{'x': ..., 'y': ..., 'z': ...}``) that error
        messages use. A formula holds numbers, ``s``, ``t``, ``pi``, ``e``, the names in
        ``params``, the operators ``+ - * / **`` (and unary ``-``), and calls of
        ``sin cos tan asin acos atan atan2 sinh cosh tanh exp log sqrt``. Functions that
        are not smooth (``abs``, ``floor``, ``min``, ``max``, ...) are refused: the field
        needs ``r`` twice differentiable in ``s`` and differentiable in ``t``
        (Assumption 2).
    params : mapping of str to float, optional
        Named constants.
    closed : bool
        Closed curve (``r(s1) = r(s0)``, checked at ``t = 0``) or open one.
    s_range : (float or str, float or str)
        Parameter interval; each end a number or a constant formula (``'2*pi'``).
    periods : sequence, optional
        Torus periods, one per coordinate, ``None`` for one that does not wrap
        (Appendix); numbers or constant formulas.
    name : str, optional
        A label (shown in ``repr``).
    samples : int
        Samples of the coarse global stage (as :class:`ParametricCurve`).

    Returns
    -------
    FormulaCurve
        A :class:`ParametricCurve`: static exactly when no formula contains ``t``; its
        derivatives are the formulas' exact ones. Field and closest points run on the
        compiled kernels when numba is installed.

    Raises
    ------
    FormulaError
        A formula that cannot be read; the message names the coordinate, shows the
        offending term and its column.
    TypeError, ValueError
        Other bad arguments. :class:`~curvefield.CurveEvaluationError` when a formula is
        not finite on the coarse samples at ``t = 0``, and
        :class:`~curvefield.DegenerateCurveError` as for any ParametricCurve.

    Examples
    --------
    >>> c = from_formulas(["a*cos(s)", "b*sin(s)"], params={"a": 2, "b": 1})
    >>> c.is_static, c.evaluate(0.0).tolist(), c.derivative(0.0).tolist()[1]
    (True, [2.0, 0.0], 1.0)
    >>> from_formulas(["cos(s)", "sin(s) + t"]).is_static
    False
    """
    return build(coords, params=params, closed=closed, s_range=s_range, periods=periods, name=name, samples=samples)

