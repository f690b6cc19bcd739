"""run_case: the Python API of `flow run`; stop and resume at any step reproduce the run."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from flow.errors import CaseError
from flow.io import read_series
from flow.runner import run_case

CASE = """\
curve: {type: fig3-left, points: 32}
time: {end: 0.003, step: 1.0e-5}
output: {every: 0.0005}
"""


def make(tmp_path, name="c", text=CASE):
    case = tmp_path / name
    case.mkdir()
    (case / "case.yaml").write_text(text)
    return case


class StopAfter:
    """should_stop: True from the ``calls``-th poll on."""

    def __init__(self, calls: int) -> None:
        self.calls = calls
        self.seen = 0

    def __call__(self) -> bool:
        self.seen += 1
        return self.seen >= self.calls


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    case = make(tmp_path_factory.mktemp("ref"))
    result = run_case(case)
    assert result.status == "finished"
    return case


def states(case):
    series = read_series(case)
    return [(float(series.times[i]), series.field(i, "step"), series.field(i, "output_index"),
             series.points(i)) for i in range(len(series))]


def test_the_run_record_times_the_stepping(reference):
    """``loop_time``: the seconds in the compiled loop's calls, a part of the run's wall time;
    ``first_step_at`` falls between the start and the last update of the record."""
    record = json.loads((reference / "output" / "run.json").read_text())
    from datetime import datetime

    assert 0.0 < record["loop_time"] < record["wall_time"]
    started, updated = (datetime.strptime(record[k], "%Y-%m-%dT%H:%M:%S%z").timestamp()
                        for k in ("started", "updated"))
    assert started <= record["first_step_at"] <= updated + 1.0  # the record has seconds


@pytest.mark.parametrize("calls", [1, 2, 7, 13])
def test_stop_between_outputs_then_resume_equals_uninterrupted(tmp_path, reference, calls):
    case = make(tmp_path)
    # Polls every 17 steps, outputs every 50: the stop falls between outputs mostly.
    stopped = run_case(case, should_stop=StopAfter(calls), poll_steps=17)
    assert stopped.status == "stopped"
    record = json.loads((case / "output" / "run.json").read_text())
    assert record["status"] == "stopped"
    assert read_series(case).field(-1, "step") == stopped.steps  # the current state is written
    resumed = run_case(case, resume=True, poll_steps=17)
    assert resumed.status == "finished"
    got, want = states(case), states(reference)
    assert [s[:3] for s in got] == [s[:3] for s in want]
    for a, b in zip(got, want, strict=True):
        np.testing.assert_allclose(a[3], b[3], rtol=0, atol=1e-12)
    history = pd.read_csv(case / "output" / "history.csv")
    expected = pd.read_csv(reference / "output" / "history.csv")
    np.testing.assert_array_equal(history["time"], expected["time"])
    np.testing.assert_array_equal(history["step"], expected["step"])


def test_resume_can_extend_the_end_time(tmp_path):
    case = make(tmp_path)
    run_case(case)
    longer = run_case(case, ["time.end=0.004"], resume=True)
    assert longer.status == "finished"
    times = read_series(case).times
    assert np.all(np.diff(times) > 0) and times[-1] == pytest.approx(0.004, abs=1e-15)
    assert len(pd.read_csv(case / "output" / "history.csv")) == len(times)


def test_resume_without_output_is_an_error(tmp_path):
    case = make(tmp_path)
    with pytest.raises(CaseError, match=r"has no earlier run to resume \(no curve.pvd\)"):
        run_case(case, resume=True)
    assert not (case / "output").exists()


def test_write_false_writes_nothing(tmp_path):
    case = make(tmp_path)
    result = run_case(case, write=False)
    assert result.status == "finished" and result.output_dir is None
    assert not (case / "output").exists()


def test_refuses_to_delete_a_foreign_directory(tmp_path):
    case = make(tmp_path)
    (case / "output").mkdir()
    (case / "output" / "thesis.tex").write_text("precious")
    with pytest.raises(CaseError, match="holds no flow run record .run.json written by flow.: refusing to delete"):
        run_case(case, force=True)
    assert (case / "output" / "thesis.tex").read_text() == "precious"


def test_a_clockwise_curve_is_reversed_and_reported(tmp_path):
    text = ("curve: {type: parametric, x1: 'cos(2*pi*u)', x2: '-sin(2*pi*u)', points: 24}\n"
            "velocity: {law: curvature}\ntangential: {kind: none}\n"
            "time: {step: 0.001, end: 0.01}\noutput: {every: 0.005}\n")
    case = make(tmp_path, text=text)
    result = run_case(case, quiet=True)
    assert result.reoriented
    assert json.loads((case / "output" / "run.json").read_text())["reoriented_input"] is True
    series = read_series(case)
    x = series.points(0)
    area = 0.5 * np.sum(np.roll(x[:, 0], 1) * x[:, 1] - x[:, 0] * np.roll(x[:, 1], 1))
    assert area > 0
    # The curve shrinks as the counter-clockwise circle would: radius sqrt(1 - 2 t).
    r_end = np.hypot(*series.points(-1).T).mean()
    assert abs(r_end - np.sqrt(1 - 2 * 0.01)) < 2e-3


def _series_files(case, name):
    from flow.io.vtp import read_vtp

    return [read_vtp(p) for p in sorted((case / "output").glob(f"{name}_*.vtp"))]


def test_curve_and_edge_files_written_at_once_are_the_files_written_in_turn(
        tmp_path, reference, monkeypatch):
    """Large snapshots write their two files in two threads (flow.runner._PARALLEL_FILES):
    the same arrays as one after the other; an error of the edge file reaches the run."""
    import flow.runner

    monkeypatch.setattr(flow.runner, "_PARALLEL_FILES", 1)
    case = make(tmp_path)
    assert run_case(case).status == "finished"
    for name in ("curve", "edges"):
        got, want = _series_files(case, name), _series_files(reference, name)
        assert len(got) == len(want) > 2
        for a, b in zip(got, want, strict=True):
            assert np.array_equal(a.points, b.points)
            for data in ("point_data", "cell_data"):
                x, y = getattr(a, data), getattr(b, data)
                assert x.keys() == y.keys()
                assert all(np.array_equal(x[k], y[k], equal_nan=True) for k in x)

    def full_disk(self, *args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(flow.runner.Output, "_write_edges", full_disk)
    with pytest.raises(OSError, match="No space left on device"):
        run_case(make(tmp_path, "full"))
