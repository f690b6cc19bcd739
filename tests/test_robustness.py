"""Interrupted runs lose nothing and resume exactly; numerical breakdown fails cleanly (issue 7)."""

from __future__ import annotations

import json
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import pyvista as pv
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from flow.case import MAX_POINTS, SCHEMA, load_case, parse_override
from flow.errors import CaseError
from flow.io import read_series
from flow.study import MAX_RUNS, load_study

FLOW = Path(sys.executable).parent / "flow"
DATA = Path(__file__).parent / "data"
N = 96
LONG = f"""\
curve: {{type: fig3-left, points: {N}}}
time: {{end: 0.03, step: 1.0e-7}}
output: {{every: 0.0005}}
"""


def start(case: Path, *args: str) -> subprocess.Popen:
    return subprocess.Popen([str(FLOW), "run", str(case), "--quiet", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_for_snapshots(case: Path, count: int, process: subprocess.Popen, limit=60.0) -> None:
    pvd = case / "output" / "curve.pvd"
    deadline = time.monotonic() + limit
    while time.monotonic() < deadline:
        if pvd.exists() and pvd.read_text().count("<DataSet") >= count:
            return
        assert process.poll() is None, process.communicate()
        time.sleep(0.01)
    raise AssertionError(f"no {count} snapshots after {limit} s")


def snapshots(case: Path) -> list[tuple[float, int, int, np.ndarray]]:
    series = read_series(case)
    return [(float(series.times[i]), series.field(i, "step"), series.field(i, "output_index"),
             series.points(i)) for i in range(len(series))]


def assert_series_readable(case: Path) -> int:
    """Every file the pvd names is complete: flow.read_series and pyvista read all of them."""
    series = read_series(case)
    for i in range(len(series)):
        mesh = series[i]
        assert mesh.n_points == N and np.all(np.isfinite(series.points(i)))
        again = pv.read(series.files[i])
        assert again.n_points == N and "curvature" in again.point_data
    reader = pv.get_reader(str(case / "output" / "curve.pvd"))
    assert len(reader.time_values) == len(series)
    return len(series)


def assert_same_run(case: Path, reference: Path) -> None:
    got, want = snapshots(case), snapshots(reference)
    assert [s[:3] for s in got] == [s[:3] for s in want]
    for (t, _, _, x), (_, _, _, y) in zip(got, want, strict=True):
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-12, err_msg=f"t = {t}")
    history, expected = (pd.read_csv(c / "output" / "history.csv") for c in (case, reference))
    assert len(history) == len(got)
    np.testing.assert_array_equal(history["time"], expected["time"])
    np.testing.assert_array_equal(history["step"], expected["step"])
    np.testing.assert_allclose(history["area"], expected["area"], rtol=1e-12)
    record = json.loads((case / "output" / "run.json").read_text())
    assert record["status"] == "finished" and record["steps"] == got[-1][1]


def assert_resume_gives(case: Path, reference: Path) -> None:
    """``flow run --resume`` of the interrupted ``case`` succeeds and gives the run
    ``reference`` (:func:`assert_same_run`)."""
    done = subprocess.run([str(FLOW), "run", str(case), "--resume", "--quiet"],
                          capture_output=True, text=True, timeout=300, check=False)
    assert done.returncode == 0, done.stderr
    assert_same_run(case, reference)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted run."""
    case = tmp_path_factory.mktemp("reference") / "long"
    case.mkdir()
    (case / "case.yaml").write_text(LONG)
    t0 = time.monotonic()
    done = subprocess.run([str(FLOW), "run", str(case), "--quiet"], capture_output=True,
                          text=True, timeout=300, check=False)
    assert done.returncode == 0, done.stderr
    wall = time.monotonic() - t0
    assert len(read_series(case)) == 61
    return case, wall


def fresh(tmp_path: Path) -> Path:
    case = tmp_path / "long"
    case.mkdir()
    (case / "case.yaml").write_text(LONG)
    return case


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143),
                                           (signal.SIGHUP, 129)],
                         ids=["SIGINT", "SIGTERM", "SIGHUP"])
def test_signal_stops_writes_the_current_state_and_resume_equals_uninterrupted(
        tmp_path, reference, sig, code):
    case = fresh(tmp_path)
    process = start(case)
    wait_for_snapshots(case, 10, process)
    process.send_signal(sig)
    out, err = process.communicate(timeout=60)
    assert process.returncode == code, err
    assert err.startswith("stopped: stopped by the user at t = ")
    record = json.loads((case / "output" / "run.json").read_text())
    assert record["status"] == "stopped" and record["reason"] == "user"
    n = assert_series_readable(case)
    assert 10 <= n < 61
    series = read_series(case)
    assert series.field(-1, "step") == record["steps"]  # the current state was written
    history = pd.read_csv(case / "output" / "history.csv")
    assert len(history) == n
    assert_resume_gives(case, reference[0])


def test_sigkill_at_random_moments_leaves_a_readable_series_and_resumes(tmp_path, reference):
    case = fresh(tmp_path)
    _, wall = reference
    rng = random.Random(7)
    counts = []
    for attempt in range(5):
        resume = ["--resume"] if (case / "output" / "curve.pvd").exists() else ["--force"]
        process = start(case, *resume)
        wait_for_snapshots(case, 1, process)
        time.sleep(rng.uniform(0.0, 0.25 * wall))
        process.kill()
        process.communicate(timeout=60)
        assert process.returncode == -signal.SIGKILL
        counts.append(assert_series_readable(case))
    assert counts[-1] < 61, "the run finished before the last kill: make LONG longer"
    assert_resume_gives(case, reference[0])
    # A kill may leave a half-written temporary file; the resumes clean them up.
    assert not [p.name for p in (case / "output").iterdir() if p.name.endswith(".tmp")]


def test_resume_after_kill_when_run_json_says_running(tmp_path, reference):
    case = fresh(tmp_path)
    process = start(case)
    wait_for_snapshots(case, 5, process)
    process.kill()
    process.communicate(timeout=60)
    assert json.loads((case / "output" / "run.json").read_text())["status"] == "running"
    assert_resume_gives(case, reference[0])


def test_resume_of_a_finished_run_does_nothing(tmp_path, reference):
    case = tmp_path / "long"
    shutil.copytree(reference[0], case)
    before = (case / "output" / "curve.pvd").read_text()
    done = subprocess.run([str(FLOW), "run", str(case), "--resume"], capture_output=True,
                          text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    assert "nothing to resume: the run in" in done.stdout
    assert (case / "output" / "curve.pvd").read_text() == before


def test_resume_refuses_a_changed_case(tmp_path, reference):
    case = tmp_path / "long"
    shutil.copytree(reference[0], case)
    before = (case / "output" / "curve.pvd").read_text()
    done = subprocess.run([str(FLOW), "run", str(case), "--resume", "--set", "curve.points=50"],
                          capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 2
    assert done.stderr.endswith("curve.points = 50: differs from the run being resumed (96); only "
                                "time.end and time.max_steps may change: pass the same --set "
                                "options, or use --force for a new run\n")
    assert (case / "output" / "curve.pvd").read_text() == before


# --------------------------------------------------------------------------- breakdown

BREAKDOWNS = {
    "nonfinite": ("curve: {type: fig3-left, points: 32}\n"
                  "velocity: {law: anisotropic, w: 'log(k)'}\n"
                  "time: {end: 0.01}\noutput: {every: 0.001}\n",
                  r"non-finite values at vertex \d+ at step 0, t = 0: reduce time.step or "
                  r"enable tangential redistribution; on a non-convex curve use a shape "
                  r"function with phi\(0\) > 0 \(e.g. smoothed with epsilon < 1\)"),
    "collapse": ("curve: {type: fig3-right, points: 200}\ntangential: {kind: none}\n"
                 "time: {end: 0.5, step: 1.0e-6}\noutput: {every: 0.01}\n",
                 r"edge \d+ collapsed \(r = [\d.e+-]+\) at step \d+, t = [\d.e-]+: reduce "
                 r"time.step or enable redistribution"),
    "turning": ("curve: {type: fig3-left, points: 128}\n"
                "velocity: {law: expression, w: '0.001', F: '-1'}\ntangential: {kind: none}\n"
                "time: {end: 0.5, step: 1.0e-3}\noutput: {every: 0.01}\n",
                r"the total turning of the tangent became [\d.]+ instead of 2 pi at step \d+, "
                r"t = [\d.]+: the curve formed a loop; reduce time.step or increase "
                r"tangential.kappa1"),
    "self-intersection": ("curve: {type: file, file: c_shape.csv}\n"
                          "velocity: {law: expression, w: '0.01', F: '-1'}\n"
                          "time: {end: 0.5, step: 1.0e-3}\noutput: {every: 0.01}\n",
                          r"edges \d+ and \d+ intersect at step \d+, t = [\d.]+: the curve "
                          r"self-intersects; reduce time.step or increase curve.points"),
    "step": ("curve: {type: fig3-left, points: 64}\n"
             "time: {end: 0.1, step: adaptive, min_step: 0.001}\n",
             r"the adaptive time step fell to [\d.e-]+ at step \d+, t = [\d.e-]+: the curve is "
             r"degenerating; increase curve.points or check the law"),
}


@pytest.mark.parametrize("kind", sorted(BREAKDOWNS))
def test_breakdown_fails_with_what_where_when_and_keeps_the_last_good_snapshot(tmp_path, kind):
    text, message = BREAKDOWNS[kind]
    case = tmp_path / kind
    case.mkdir()
    (case / "case.yaml").write_text(text)
    shutil.copy(DATA / "c_shape.csv", case)
    done = subprocess.run([str(FLOW), "run", str(case), "--quiet"], capture_output=True,
                          text=True, timeout=300, check=False)
    assert done.returncode == 3, done.stdout + done.stderr
    assert "Traceback" not in done.stderr
    record = json.loads((case / "output" / "run.json").read_text())
    assert record["status"] == "failed"
    assert record["reason"] == kind
    assert __import__("re").fullmatch(message, record["message"]), record["message"]
    assert done.stderr.startswith("failed: " + record["message"])
    series = read_series(case)
    assert len(series) >= 1
    last = series.points(-1)
    assert np.all(np.isfinite(last))
    assert series.field(-1, "step") <= record["steps"]
    history = pd.read_csv(case / "output" / "history.csv")
    assert len(history) == len(series)


# --------------------------------------------------------------------------- fuzzing (issue 11)
# Random --set options and random study files: only CaseError comes out (one line), no code
# runs (an audit hook sees no exec/import/process/file write), and whatever is accepted is
# within the bounds (points, runs).

PWNED = "PWNED"
FUZZ = settings(max_examples=150, deadline=None,
                suppress_health_check=[HealthCheck.too_slow,
                                       HealthCheck.function_scoped_fixture])


class _Audit:
    """Records code execution, processes, imports and files opened for writing, when armed."""

    def __init__(self) -> None:
        self.armed = False
        self.events: list[tuple[str, tuple]] = []
        sys.addaudithook(self)

    def __call__(self, event: str, args: tuple) -> None:
        if not self.armed:
            return
        if event in ("exec", "os.system", "subprocess.Popen", "os.exec", "os.posix_spawn",
                     "os.fork", "ctypes.dlopen", "import", "socket.connect"):
            self.events.append((event, args))
        elif event == "open" and len(args) > 1 and isinstance(args[1], str) and (
                set(args[1]) & set("wax+")):
            self.events.append((event, args))


AUDIT = _Audit()


def _audited(function, *args) -> object:
    """``function(*args)``: a CaseError (one line) or its result; no dangerous event."""
    AUDIT.events.clear()
    AUDIT.armed = True
    try:
        return function(*args)
    except CaseError as err:
        message = str(err)
        assert "\n" not in message and len(message) < 600, message
        return err
    finally:
        AUDIT.armed = False
        assert AUDIT.events == [], AUDIT.events[:3]


SET_KEYS = sorted({*(f"{s}.{k}" for s in SCHEMA for k in SCHEMA[s]), "name", "description"})
FRAGMENTS = ["[", "]", "{", "}", ",", ": ", " ", "-", "&a ", "*a",
             "!!python/object/apply:os.system", "!!binary ", "!!int ", "!!float ", "'", '"', "0x1F", "0o17", "010", "1:30", "yes",
             "off", ".inf", "-.inf", ".nan", "9" * 60, "1e308", "1e-300", "~", "null", "# c",
             "\n", "\t", "|", ">", "?", "%YAML 1.1", "@", "`", "<<", "2001-01-01",
             "__import__('os').system('touch PWNED')", "..", "=", "circle", "N", "**", "0.5",
             "adaptive", "square.csv", "/etc/passwd", "../..", "1e300", "-1"]
set_values = st.one_of(
    st.text(max_size=30),
    st.lists(st.sampled_from(FRAGMENTS), max_size=12).map("".join),
    st.integers().map(str),
    st.floats().map(repr),
    st.sampled_from(["[" * 40 + "]" * 40, "9" * 5000, "[" + "1," * 12000 + "1]", "&a [*a]",
                     "x" * 300_000]),
)
set_keys = st.one_of(st.sampled_from(SET_KEYS), st.text(max_size=16),
                     st.lists(st.sampled_from(["curve", "time", "points", "x", "", " "]),
                              max_size=6).map(".".join))


def _not_slow(option: str) -> bool:
    """Options that make a valid but slow case (N above 2000) are left out."""
    try:
        key, value = parse_override(option)
    except CaseError:
        return True
    return not (key == "curve.points" and isinstance(value, int | float)
                and not isinstance(value, bool) and 2000 < value <= MAX_POINTS)


@pytest.fixture(scope="module")
def fuzz_case(tmp_path_factory) -> Path:
    directory = tmp_path_factory.mktemp("fuzz") / "c"
    directory.mkdir()
    for name in ("square.csv", "square.png"):
        shutil.copy(DATA / name, directory / name)
    (directory / "case.yaml").write_text("curve: {type: circle, points: 16}\ntime: {end: 0.01}\n")
    load_case(directory)  # imports done before the audit is armed
    load_case(directory, ["velocity.law=geodesic", "velocity.image=square.png",
                          "curve.type=file", "curve.file=square.csv"])
    return directory


@FUZZ
@given(options=st.lists(st.tuples(set_keys, set_values).map("=".join), min_size=1, max_size=3))
def test_random_set_options_raise_only_case_errors(fuzz_case, monkeypatch, options):
    assume(all(_not_slow(o) for o in options))
    monkeypatch.chdir(fuzz_case)
    result = _audited(load_case, fuzz_case, options)
    if not isinstance(result, CaseError):
        assert result.x0.shape[0] <= 2000
    assert not (fuzz_case / PWNED).exists()


def _study_base() -> dict:
    return {"case": "case.yaml", "sweep": {"curve.points": [12, 16]},
            "measures": {"defects": {}},
            "table": [{"layout": "grid", "rows": "curve.points", "measures": ["DL"]}]}


STUDY_KEYS = ["name", "description", "case", "set", "sweep", "variants", "measures", "table"]
study_scalars = st.one_of(
    st.none(), st.booleans(), st.integers(), st.floats(), st.text(max_size=20),
    st.sampled_from(["case.yaml", "../case.yaml", "/etc/passwd", "curve.points", "tcp://x:1",
                     ">1500000000", ".1000000f", ".7f", "measure", "grid", "eoc", "DL",
                     "errors", "defects", "0.1 * N**-2", "__import__('os')", 10**400]))
study_values = st.recursive(study_scalars, lambda children: st.lists(children, max_size=5)
                            | st.dictionaries(st.one_of(st.sampled_from(
                                [*STUDY_KEYS, "curve.points", "tangential.epsilon",
                                 "time.end", "layout", "rows", "columns", "format", "values",
                                 "column", "where", "published", "t_M", "M"]),
                                st.text(max_size=10)), children, max_size=5), max_leaves=20)
# Sweeps of random sizes on several axes: the run bound must hold for whatever is accepted.
sweeps = st.dictionaries(st.sampled_from(["curve.points", "tangential.epsilon",
                                          "tangential.kappa1", "time.end", "time.lambda"]),
                         st.lists(st.integers(3, 10**6), min_size=1, max_size=40, unique=True),
                         min_size=1, max_size=5)


@pytest.fixture(scope="module")
def fuzz_study(tmp_path_factory) -> Path:
    directory = tmp_path_factory.mktemp("fuzz-study")
    (directory / "case.yaml").write_text("curve: {type: circle, points: 12}\ntime: {end: 0.01}\n")
    (directory / "study.yaml").write_text(yaml_dump(_study_base()))
    load_study(directory)
    return directory


def yaml_dump(document) -> str:
    import yaml

    return yaml.safe_dump(document, sort_keys=False, allow_unicode=True)


@FUZZ
@given(data=st.data())
def test_random_study_files_raise_only_case_errors(fuzz_study, monkeypatch, data):
    document = _study_base()
    how = data.draw(st.sampled_from(["replace", "add", "sweep", "text"]), label="how")
    if how == "replace":
        document[data.draw(st.sampled_from(STUDY_KEYS), label="key")] = data.draw(
            study_values, label="value")
    elif how == "add":
        document[data.draw(st.text(max_size=10), label="key")] = data.draw(study_values)
    elif how == "sweep":
        document["sweep"] = data.draw(sweeps, label="sweep")
        document.pop("table")
    if how == "text":
        text = data.draw(st.one_of(st.text(max_size=200), st.lists(
            st.sampled_from(FRAGMENTS + ["case: case.yaml\n", "sweep:\n", "  curve.points: ",
                                         "measures: {defects: {}}\n"]), max_size=20)
            .map("".join)), label="text")
    else:
        try:
            text = yaml_dump(document)
        except (ValueError, OverflowError):
            assume(False)
    (fuzz_study / "study.yaml").write_text(text, encoding="utf-8", errors="surrogatepass")
    monkeypatch.chdir(fuzz_study)
    result = _audited(load_study, fuzz_study)
    if not isinstance(result, CaseError):
        assert 1 <= len(result.runs) <= MAX_RUNS
    assert not (fuzz_study / PWNED).exists() and not (fuzz_study / "output").exists()
