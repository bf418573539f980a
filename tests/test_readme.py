"""The README's example runs and shows what it says: |psi| = v_r, D = 0 on the curve."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

import numpy as np

README = Path(__file__).resolve().parents[1] / "README.md"


def python_blocks(text: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_readme_example_runs_and_holds_the_norm():
    blocks = python_blocks(README.read_text())
    assert blocks, "the README must show a Python example"
    namespace: dict = {}
    with contextlib.redirect_stdout(io.StringIO()):
        for code in blocks:
            exec(compile(code, str(README), "exec"), namespace)
    sample = namespace["sample"]
    # The example's second point, (6, 0, 5) = r(0) of eq. (54), is on the curve.
    assert float(sample.distance[1]) == 0.0
    # |psi| = v_r = 1.2 (eq. 24), to rounding.
    np.testing.assert_allclose(np.linalg.norm(sample.psi, axis=-1), 1.2, rtol=1e-12)
    J, dpsi_dt = namespace["J"], namespace["dpsi_dt"]
    assert J.shape == (2, 3, 3) and dpsi_dt.shape == (2, 3)
