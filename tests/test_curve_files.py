"""Curve files (curvefield.load_curve, dump_curve): the schema, YAML and TOML, and every error.

- The example files in examples/curves/ give the curves they describe: the saddle of
  eq. (55) equals the library's saddle, the path equals SampledCurve.from_waypoints.
- A YAML file and the TOML file with the same content give identical curves.
- dump_curve then load_curve gives the same curve back.
- Every error names the file, the line and the key; formula errors also the term and column.
"""

from __future__ import annotations

import pathlib
import time

import numpy as np
import pytest

pytest.importorskip("sympy")

import curvefield
from curvefield import CurveEvaluationError, DegenerateCurveError, SampledCurve, load_curve
from curvefield.curves import (
    CurveFileError,
    FormulaCurve,
    FormulaError,
    deforming_saddle,
    dump_curve,
    from_formulas,
)

EXAMPLES = pathlib.Path(__file__).resolve().parents[1] / "examples" / "curves"
SADDLE_YAML = EXAMPLES / "saddle.yaml"
PATH_TOML = EXAMPLES / "path.toml"

SADDLE_TOML = """\
# eq. (55), the TOML twin of examples/curves/saddle.yaml
version = 1
type = "formula"
name = "deforming saddle (eq. 55)"
s_range = [0, "2*pi"]
closed = true

[params]
c1 = 5.0
c2 = 5.0
c3 = 3.5
omega1 = 0.05
omega2 = 0.025
h0 = 7.0

[r]
x = "cos(omega1*t)*c1*cos(s) - sin(omega1*t)*c2*sin(s)"
y = "sin(omega1*t)*c1*cos(s) + cos(omega1*t)*c2*sin(s)"
z = "h0 + c3*cos(omega2*t)*cos(s)**2"
"""

PATH_YAML = """\
version: 1
type: waypoints
name: warehouse aisle
closed: false
points:
  - [0.0, 0.0]
  - [4.0, 0.0]
  - [6.0, 2.0]
  - [6.0, 5.0]
  - [9.0, 7.0]
  - [12.0, 7.0]
"""

PATH_POINTS = [[0.0, 0.0], [4.0, 0.0], [6.0, 2.0], [6.0, 5.0], [9.0, 7.0], [12.0, 7.0]]


def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def _same_curve(a, b, times=(0.0, 3.3, -40.0)):
    """r and every derivative identical at many s and t."""
    assert type(a) is type(b) and a.dim == b.dim and a.closed == b.closed
    assert a.s_range == b.s_range and a.periods == b.periods and a.is_static == b.is_static
    s = np.linspace(a.s_range[0] - 0.3, a.s_range[1] + 0.3, 97)
    names = ["evaluate", "derivative", "second_derivative"]
    if a.has_time_parametrization:
        names.append("time_derivative")
    for t in times:
        for name in names:
            np.testing.assert_array_equal(getattr(a, name)(s, t), getattr(b, name)(s, t), err_msg=name)


# ----------------------------------------------------------------------------------------
# The examples, YAML == TOML, round trips
# ----------------------------------------------------------------------------------------

def test_example_saddle_is_eq_55():
    pytest.importorskip("yaml")
    c = load_curve(SADDLE_YAML)
    assert isinstance(c, FormulaCurve) and c.name == "deforming saddle (eq. 55)"
    assert c.coordinates == ("x", "y", "z") and c.closed and not c.is_static
    L = deforming_saddle()  # the paper's constants are the library's defaults
    s = np.linspace(0.0, 2 * np.pi, 301)
    for t in (0.0, 10.0, 250.0):
        for name in ("evaluate", "derivative", "second_derivative", "time_derivative"):
            np.testing.assert_allclose(getattr(c, name)(s, t), getattr(L, name)(s, t), rtol=0, atol=1e-12)
    assert curvefield.load_curve is load_curve


def test_example_path_is_the_spline_through_its_waypoints():
    c = load_curve(PATH_TOML)
    ref = SampledCurve.from_waypoints(PATH_POINTS, closed=False)
    _same_curve(c, ref, times=(0.0,))
    np.testing.assert_array_equal(c.points, np.array(PATH_POINTS))


def test_yaml_and_toml_give_the_same_curve(tmp_path):
    pytest.importorskip("yaml")
    _same_curve(load_curve(SADDLE_YAML), load_curve(_write(tmp_path, "saddle.toml", SADDLE_TOML)))
    _same_curve(load_curve(PATH_TOML), load_curve(_write(tmp_path, "path.yml", PATH_YAML)), times=(0.0,))


def test_formula_options_and_list_form(tmp_path):
    pytest.importorskip("yaml")
    text = """\
version: 1
type: formula
params: {a: 2.0, w: 2*pi/a}       # a constant formula of the params above
r: ["a*cos(s)", "sin(s)", "0.5*s"]
s_range: [0, 4*pi]
closed: false
samples: 300
"""
    c = load_curve(_write(tmp_path, "helix.yaml", text))
    ref = from_formulas(["a*cos(s)", "sin(s)", "0.5*s"], params={"a": 2.0, "w": np.pi}, closed=False,
                        s_range=(0, 4 * np.pi), samples=300)
    _same_curve(c, ref)
    assert c.params["w"] == pytest.approx(np.pi, rel=1e-15) and c.samples == 300
    torus = """\
version = 1
type = "formula"
r = ["s", "1 + 0.5*sin(s)"]
periods = ["2*pi", "none"]
"""
    c = load_curve(_write(tmp_path, "torus.toml", torus))
    assert c.periods == (2 * np.pi, None)
    wp = 'version = 1\ntype = "waypoints"\nperiods = [6.283185307179586, false]\npoints = [[0, 1], [2, 1.5], [4, 1]]\n'
    c = load_curve(_write(tmp_path, "wind.toml", wp))
    assert c.periods == (2 * np.pi, None) and c.closed


@pytest.mark.parametrize("suffix", [".yaml", ".toml"])
def test_dump_then_load_is_the_same_curve(tmp_path, suffix):
    if suffix == ".yaml":
        pytest.importorskip("yaml")
    curves = [
        from_formulas({"x": "cos(s) + 0.1*t", "y": "sin(s)*exp(-0.01*t**2)"}, params={"k": 0.1 + 0.2}, name="a",
                      samples=512),
        from_formulas(["s", "1 + 0.5*sin(s)"], periods=("2*pi", None)),
        from_formulas(["cos(s)", "sin(s)", "s/3"], closed=False, s_range=(-1.0, 5.0)),
        SampledCurve.from_waypoints(PATH_POINTS, closed=False),
        SampledCurve.from_waypoints([[0, 1], [2, 1.5], [4, 1]], periods=(2 * np.pi, None)),
    ]
    for i, c in enumerate(curves):
        p = tmp_path / f"c{i}{suffix}"
        dump_curve(c, p)
        back = load_curve(p)
        _same_curve(back, c, times=(0.0, 1.5) if not c.is_static else (0.0,))
        if isinstance(c, FormulaCurve):
            assert back.formulas == c.formulas and dict(back.params) == dict(c.params) and back.name == c.name
    with pytest.raises(TypeError, match="FormulaCurve or a static SampledCurve"):
        dump_curve(deforming_saddle(), tmp_path / "x.toml")
    with pytest.raises(ValueError, match="must end in one of"):
        dump_curve(curves[0], tmp_path / "x.json")


# ----------------------------------------------------------------------------------------
# Errors: file, line, key
# ----------------------------------------------------------------------------------------

def _file_error(tmp_path, name, text, cls=CurveFileError):
    p = _write(tmp_path, name, text)
    with pytest.raises(cls) as info:
        load_curve(p)
    assert str(p) in str(info.value)
    return info.value


def test_unknown_keys_are_named_with_their_line(tmp_path):
    pytest.importorskip("yaml")
    e = _file_error(tmp_path, "a.yaml", "version: 1\ntype: formula\nr: [cos(s), sin(s)]\nclosd: false\n")
    assert e.key == "closd" and e.line == 4 and "unknown key" in str(e) and "closed" in str(e)
    assert f"{e.path}, line 4: closd: unknown key" in str(e)
    e = _file_error(tmp_path, "b.toml", 'version = 1\ntype = "waypoints"\npoints = [[0, 0], [1, 1]]\n'
                    'closed = false\nparams = {a = 1}\n')
    assert e.key == "params" and e.line == 5  # params belong to formula curves
    e = _file_error(tmp_path, "c.toml", 'version = 1\ntype = "formula"\n\n[r]\nx = "cos(s)"\ny = "sin(s)"\n'
                    '\n[extra]\nq = 1\n')
    assert e.key == "extra" and e.line == 8


def test_formula_errors_carry_the_file_line_term_and_column(tmp_path):
    pytest.importorskip("yaml")
    text = SADDLE_YAML.read_text().replace("h0 + c3*cos(omega2*t)", "h0 + c3*cos(omega3*t)")
    e = _file_error(tmp_path, "saddle.yaml", text, FormulaError)
    line = 1 + text.splitlines().index("  z: h0 + c3*cos(omega3*t)*cos(s)**2")
    assert e.line == line and e.coordinate == "z" and e.term == "omega3" and e.column == 13
    assert f"saddle.yaml, line {line}: formula for z: unknown name 'omega3'" in str(e)
    toml = SADDLE_TOML.replace('y = "sin(omega1*t)', 'y = "sin(omega1*t).real')
    e = _file_error(tmp_path, "saddle.toml", toml, FormulaError)
    assert e.line == 1 + toml.splitlines().index(next(x for x in toml.splitlines() if x.startswith("y = ")))
    assert e.coordinate == "y" and "attributes" in str(e) and e.column == 1
    e = _file_error(tmp_path, "r.toml", 'version = 1\ntype = "formula"\ns_range = [0, "2*pie"]\n'
                    'r = ["cos(s)", "sin(s)"]\n', FormulaError)
    assert e.line == 3 and e.coordinate == "s_range[1]" and e.term == "pie"
    e = _file_error(tmp_path, "l.yaml", "version: 1\ntype: formula\nr:\n  - cos(s)\n  - sin(s) + abs(s)\n",
                    FormulaError)
    assert e.line == 5 and e.coordinate == "r[1]" and e.term == "abs(s)" and e.column == 10


def test_schema_errors(tmp_path):
    pytest.importorskip("yaml")
    base = "type: formula\nr: [cos(s), sin(s)]\n"
    e = _file_error(tmp_path, "v0.yaml", base)
    assert "'version' is required" in str(e)
    e = _file_error(tmp_path, "v2.yaml", "version: 2\n" + base)
    assert e.key == "version" and e.line == 1 and "version 1" in str(e)
    e = _file_error(tmp_path, "t.yaml", "version: 1\ntype: spline\n")
    assert e.key == "type" and e.line == 2 and "'formula', 'waypoints'" in str(e)
    e = _file_error(tmp_path, "c.yaml", "version: 1\n" + base + "closed: maybe\n")
    assert e.key == "closed" and e.line == 4 and "true or false" in str(e)
    e = _file_error(tmp_path, "n.yaml", "version: 1\n" + base + "samples: 3\n")
    assert e.key == "samples" and "integer >= 8" in str(e)
    e = _file_error(tmp_path, "r.yaml", "version: 1\ntype: formula\nr: cos(s)\n")
    assert e.key == "r" and e.line == 3
    e = _file_error(tmp_path, "r1.yaml", "version: 1\ntype: formula\nr: [cos(s)]\n")
    assert e.key == "r" and "at least 2" in str(e)
    e = _file_error(tmp_path, "rn.yaml", "version: 1\ntype: formula\nr: [cos(s), [1, 2]]\n")
    assert e.key == "r[1]" and "formula (text)" in str(e)
    e = _file_error(tmp_path, "p.yaml", "version: 1\n" + base + "params: {a: [1]}\n")
    assert e.key == "params.a" and e.line == 4
    e = _file_error(tmp_path, "sr.yaml", "version: 1\n" + base + "s_range: [0]\n")
    assert e.key == "s_range" and e.line == 4
    e = _file_error(tmp_path, "list.yaml", "- version: 1\n")
    assert "mapping of keys" in str(e) and e.line == 1
    e = _file_error(tmp_path, "empty.yaml", "# nothing\n")
    assert "empty" in str(e)
    e = _file_error(tmp_path, "dup.yaml", "version: 1\n" + base + "r: [s, s]\n")
    assert "appears twice (first on line 3)" in str(e) and e.line == 4


def test_waypoint_errors(tmp_path):
    head = 'version = 1\ntype = "waypoints"\n'
    e = _file_error(tmp_path, "a.toml", head + "points = [[0, 0], [1, 2, 3]]\n")
    assert e.key == "points[1]" and e.line == 3 and "first point has 2" in str(e)
    e = _file_error(tmp_path, "b.toml", head + 'points = [[0, 0], [1, "x"]]\n')
    assert e.key == "points[1]" and "finite numbers" in str(e)
    e = _file_error(tmp_path, "c.toml", head + "points = [[0, 0], [1, nan]]\n")
    assert e.key == "points[1]" and "finite numbers" in str(e)
    e = _file_error(tmp_path, "d.toml", head + "points = 3\n")
    assert e.key == "points" and e.line == 3
    e = _file_error(tmp_path, "e.toml", head + "closed = true\npoints = [[0, 0], [1, 0]]\n", ValueError)
    assert "line 4" in str(e) and "at least 3 points" in str(e)  # SampledCurve's own message, located
    e = _file_error(tmp_path, "f.toml", head + "periods = [1.0]\npoints = [[0, 0], [1, 0], [1, 1]]\n", ValueError)
    assert "line 4" in str(e) and "one entry per coordinate" in str(e)


def test_curve_errors_keep_their_class_and_gain_the_line(tmp_path):
    e = _file_error(tmp_path, "open.toml", 'version = 1\ntype = "formula"\nr = ["cos(s)", "sin(s)", "s"]\n',
                    DegenerateCurveError)
    assert "open.toml, line 3" in str(e) and "does not close" in str(e)
    e = _file_error(tmp_path, "nan.toml", 'version = 1\ntype = "formula"\n\n[r]\nx = "cos(s)"\ny = "log(sin(s))"\n',
                    CurveEvaluationError)
    assert "nan.toml, line 4" in str(e) and "non-finite" in str(e)


def test_bad_files_and_paths(tmp_path):
    pytest.importorskip("yaml")
    e = _file_error(tmp_path, "syntax.yaml", "version: 1\ntype: formula\nr: [cos(s), sin(s)\n")
    assert "not valid YAML" in str(e) and e.line is not None
    e = _file_error(tmp_path, "syntax.toml", 'version = 1\ntype = "formula"\nr = ["cos(s)", \n')
    assert "not valid TOML" in str(e) and e.line is not None
    e = _file_error(tmp_path, "bytes.toml", "")
    assert "'version' is required" in str(e)
    p = tmp_path / "latin.toml"
    p.write_bytes('name = "caf\xe9"\n'.encode("latin-1"))
    with pytest.raises(CurveFileError, match="UTF-8"):
        load_curve(p)
    with pytest.raises(ValueError, match="must end in one of .yaml, .yml, .toml"):
        load_curve(tmp_path / "curve.json")
    with pytest.raises(TypeError, match="path must be a str"):
        load_curve(3)
    with pytest.raises(FileNotFoundError):
        load_curve(tmp_path / "missing.yaml")


def test_yaml_is_read_safely(tmp_path):
    """No tag constructs a Python object, and aliases cannot blow a small file up."""
    pytest.importorskip("yaml")
    target = tmp_path / "touched"
    e = _file_error(tmp_path, "tag.yaml", f"version: 1\ntype: formula\nname: !!python/object/apply:os.system "
                    f"['touch {target}']\nr: [cos(s), sin(s)]\n")
    assert e.line == 3 and "cannot read this value" in str(e)
    assert not target.exists()
    bomb = ["version: 1", "type: formula", "a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    for k in range(1, 9):
        bomb.append(f"a{k}: &a{k} [" + ", ".join([f"*a{k - 1}"] * 10) + "]")
    start = time.perf_counter()
    e = _file_error(tmp_path, "bomb.yaml", "\n".join(bomb) + "\n")
    assert "too many values" in str(e)
    assert time.perf_counter() - start < 10.0
    e = _file_error(tmp_path, "rec.yaml", "version: 1\ntype: formula\nr: &r [cos(s), *r]\n")
    assert "nested too deeply" in str(e) and e.line == 3  # a recursive alias
