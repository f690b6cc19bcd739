"""flow bench: the JSON output, and the C reference bench/step.c computing the same step."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from flow import bench, exact
from flow.errors import FlowError


def test_json_output_is_one_list_with_positive_numbers(capsys):
    assert bench.run_bench((64,), steps=200, repeat=1, as_json=True) == 0
    out = capsys.readouterr().out
    rows = json.loads(out)
    assert isinstance(rows, list) and len(rows) == 1
    row = rows[0]
    assert set(row) == {"N", "steps", "seconds", "ns_per_point_step"}
    assert row["N"] == 64 and row["steps"] == 200
    assert row["seconds"] > 0.0 and row["ns_per_point_step"] > 0.0


def test_too_many_steps_is_an_error_not_a_timing(capsys):
    # tau = 0.1/N^2 reaches the extinction time T = 1 after 10 N^2 steps.
    assert bench.run_bench((16,), steps=5000, as_json=True) == 1
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "use fewer steps" in captured.err


@pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is not installed")
@pytest.mark.skipif(not bench.REFERENCE.is_file(), reason="bench/step.c is not in this checkout")
def test_c_reference_is_the_same_step(tmp_path):
    n, steps = 64, 500
    program = bench.compile_reference(tmp_path)
    _, x_c = bench.run_reference(program, n, steps, repeat=1)
    _, x_flow = bench.run_flow(n, steps, repeat=1)
    # The vertex moves by about 3e-2 in 500 steps, so 1e-9 tells the same step from a near one.
    moved = np.linalg.norm(x_flow[0] - exact.ellipse(n, 3.0, 1.0)[0])
    assert moved > 1e-2
    assert np.linalg.norm(x_c - x_flow[0]) <= 1e-9 * np.linalg.norm(x_flow[0]), (x_c, x_flow[0])
    assert bench.check_agreement(n, steps, x_flow[0], x_c) <= bench.AGREEMENT


def test_disagreeing_reference_is_reported():
    with pytest.raises(FlowError, match="no longer computes the same step"):
        bench.check_agreement(64, 500, np.array([3.0, 0.0]), np.array([3.0, 1e-6]))
