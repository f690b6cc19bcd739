"""``flow study``: sweeps on Dask (a LocalCluster and a separately started scheduler)."""

from __future__ import annotations

import contextlib
import csv
import math
import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import published
import pytest
import yaml

from flow import study
from flow.cli import study_command
from flow.errors import CaseError

ROOT = Path(__file__).resolve().parents[1]
CASES = ROOT / "cases"
EOC_STUDY = CASES / "table2-5-eoc-affine"


def write_study(directory: Path, document: dict) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    (directory / "study.yaml").write_text(yaml.safe_dump(document, sort_keys=False))
    return directory


def eoc_study(directory: Path, points, epsilons) -> Path:
    """The repository's Tables 2-5 study reduced to some N and eps (its published values)."""
    document = yaml.safe_load((EOC_STUDY / "study.yaml").read_text())
    document["case"] = str(EOC_STUDY / "case.yaml")
    document["sweep"] = {"curve.points": list(points), "tangential.epsilon": list(epsilons)}
    document["table"] = [t for t in document["table"]
                         if t["where"]["tangential.epsilon"] in epsilons]
    for table in document["table"]:
        table["published"] = {n: rows for n, rows in table["published"].items() if n in points}
    return write_study(directory, document)


def read_rows(path: Path) -> list[dict]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


# Tables 2 and 3 as printed (in the study file): (eps, N) -> rows q = 1, 2, inf (labelled "p"
# in the paper) of E_{p,q} for the spatial p = 1, 2, inf (docs/method.md, "Reading Tables 2-5").
PUBLISHED = {(eps, n): published.errors(eps, n) for eps in (0.0, 0.1) for n in (16, 32)}
PUBLISHED_EOC = {(eps, 32): published.eoc(eps, 32)[0][0] for eps in (0.0, 0.1)}  # EOC_{1,1}


def check_published(results: list[dict], keys) -> None:
    values = {(float(r["tangential.epsilon"]), int(r["curve.points"]), r["measure"]):
              float(r["value"]) for r in results}
    for eps, n in keys:
        for i, q in enumerate(("1", "2", "inf")):
            for j, p in enumerate(("1", "2", "inf")):
                got = values[(eps, n, f"E_p{p}_q{q}")]
                want = PUBLISHED[(eps, n)][i][j]
                assert got == pytest.approx(want, rel=1e-4), (eps, n, p, q, got, want)


def test_small_eoc_study_on_a_local_cluster_then_rerun_skips(tmp_path, capsys):
    directory = eoc_study(tmp_path / "eoc", [16, 32], [0, 0.1])
    assert study.run_study(str(directory), workers=2) == 0
    out = directory / "output"
    runs = read_rows(out / "runs.csv")
    assert [r["status"] for r in runs] == ["finished"] * 4
    assert {(r["curve.points"], r["tangential.epsilon"]) for r in runs} == {
        ("16", "0"), ("16", "0.1"), ("32", "0"), ("32", "0.1")}
    results = read_rows(out / "results.csv")
    assert list(results[0]) == ["curve.points", "tangential.epsilon", "measure", "value"]
    # 9 errors per run, 9 EOC for each N = 32 run.
    assert len(results) == 4 * 9 + 2 * 9
    check_published(results, PUBLISHED)
    for (eps, n), want in PUBLISHED_EOC.items():
        got = [float(r["value"]) for r in results if r["measure"] == "EOC_p1_q1"
               and float(r["tangential.epsilon"]) == eps and int(r["curve.points"]) == n]
        assert got == [pytest.approx(want, abs=5e-4)]
    table = (out / "table.md").read_text()
    assert "## Table 2: eps = 0" in table and "## Table 3: eps = 0.1" in table
    assert "| 16 | 1 | 0.5380220 (0.5380220) |" in table
    assert table.count("(reproduced to 0.0001;") == 2
    progress = capsys.readouterr().out
    assert "[4/4]" in progress and "finished in" in progress

    # A rerun finds every run done: nothing is submitted and the files stay as they are.
    before = {name: (out / name).read_bytes() for name in ("results.csv", "runs.csv")}
    started = time.perf_counter()
    assert study.run_study(str(directory)) == 0
    assert time.perf_counter() - started < 5.0  # no cluster was started
    assert "4 of 4 runs already done, skipped" in capsys.readouterr().out
    assert {name: (out / name).read_bytes() for name in before} == before


def free_port() -> int:
    with contextlib.closing(socket.socket()) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def dask_command(name: str) -> list[str]:
    script = Path(sys.executable).parent / "dask"
    if script.exists():
        return [str(script), name]
    module = {"scheduler": "distributed.cli.dask_scheduler",
              "worker": "distributed.cli.dask_worker"}
    return [sys.executable, "-m", module[name]]


def test_same_study_on_a_separately_started_scheduler(tmp_path):
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    logs = tmp_path / "logs"
    logs.mkdir()
    processes: list[subprocess.Popen] = []
    with contextlib.ExitStack() as files:
        def start(command: list[str], log: str) -> None:
            stream = files.enter_context((logs / log).open("w"))
            processes.append(subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=stream,
                                              env=os.environ.copy()))

        try:
            start([*dask_command("scheduler"), "--host", "127.0.0.1", "--port", str(port),
                   "--no-dashboard"], "scheduler.log")
            for i in range(2):
                start([*dask_command("worker"), address, "--nthreads", "1", "--no-dashboard",
                       "--name", f"w{i}"], f"worker{i}.log")
            directory = eoc_study(tmp_path / "eoc", [16], [0, 0.1])
            assert study.run_study(str(directory), scheduler=address, quiet=True) == 0
            results = read_rows(directory / "output" / "results.csv")
            assert len(results) == 2 * 9
            check_published(results, [(0.0, 16), (0.1, 16)])
        finally:
            for process in reversed(processes):
                process.terminate()
            for process in reversed(processes):
                try:
                    process.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    process.kill()
                    process.wait()


def test_failing_combinations_are_recorded_and_the_others_finish(tmp_path, capsys):
    # curve.points = 2 is an invalid case; time.step = 0.2 breaks the evolution down.
    directory = write_study(tmp_path / "fail", {
        "case": str(EOC_STUDY / "case.yaml"),
        "set": {"time.end": 1.55},
        "sweep": {"curve.points": [16, 2], "time.step": ["0.1 * N**-2", 0.2]},
        "measures": {"errors": {"exact": "affine-ellipse", "t_M": 1.5, "M": 20}},
        "table": [{"layout": "grid", "rows": "curve.points", "columns": "measure",
                   "where": {"time.step": "0.1 * N**-2"}, "measures": ["E_p1_q1"]}],
    })
    assert study.run_study(str(directory), workers=2) == study.EXIT_FAILED
    runs = {(r["curve.points"], r["time.step"]): r for r in read_rows(directory / "output"
                                                                       / "runs.csv")}
    assert runs[("16", "0.1 * N**-2")]["status"] == "finished"
    for key in [("2", "0.1 * N**-2"), ("2", "0.2"), ("16", "0.2")]:
        assert runs[key]["status"] == "failed", key
    assert "curve.points = 2: must be >= 3" in runs[("2", "0.2")]["message"]
    assert runs[("16", "0.2")]["message"]
    results = read_rows(directory / "output" / "results.csv")
    assert {(r["curve.points"], r["time.step"]) for r in results} == {("16", "0.1 * N**-2")}
    table = (directory / "output" / "table.md").read_text()
    assert "| 2 | failed |" in table
    assert "## Failed runs" in table and "must be >= 3" in table
    capsys.readouterr()

    # A rerun retries the failed runs only.
    assert study.run_study(str(directory), workers=1) == study.EXIT_FAILED
    out = capsys.readouterr().out
    assert "1 of 4 runs already done, skipped" in out
    assert "3 failed, 1 skipped" in out


def test_stop_cancels_pending_runs_and_keeps_the_study_resumable(tmp_path):
    directory = eoc_study(tmp_path / "eoc", [16, 32], [0])
    assert study.run_study(str(directory), workers=1, quiet=True,
                           should_stop=lambda: True) == study.EXIT_STOPPED
    assert read_rows(directory / "output" / "runs.csv") == []
    assert "0 of 2 runs done" in (directory / "output" / "table.md").read_text()


@pytest.fixture
def base(tmp_path) -> dict:
    shutil.copy(EOC_STUDY / "case.yaml", tmp_path / "case.yaml")
    return {"case": "case.yaml", "sweep": {"curve.points": [16, 32]},
            "measures": {"errors": {"t_M": 1.5}}}


@pytest.mark.parametrize(("change", "message"), [
    ({"swep": {}}, r"unknown key 'swep' \(did you mean 'sweep'\?\)"),
    ({"sweep": {"curve.pionts": [16]}}, r"unknown key 'sweep.curve.pionts' \(did you mean "
                                        r"'points'\?\)"),
    ({"sweep": {"curv.points": [16]}}, r"unknown key 'sweep.curv' \(did you mean 'curve'\?\)"),
    ({"sweep": {"points": [16]}}, r"sweep = 'points': must be a dotted case key"),
    ({"sweep": {"curve.points": 16}}, r"sweep.curve.points = 16: must be a non-empty list"),
    ({"sweep": {"curve.points": [16, 16.0]}}, r"must not repeat a value"),
    ({"sweep": {}}, r"sweep: is required"),
    ({"case": "missing.yaml"}, r"case = 'missing.yaml': file not found"),
    ({"measures": {"errors": {}}}, r"measures.errors.t_M: is required"),
    ({"measures": {"errors": {"t_M": 1.5, "exact": "circle"}}},
     r"measures.errors.exact = 'circle': must be one of affine-ellipse, weighted-ellipse"),
    ({"measures": {"errors": {"t_M": 1.5, "N": 3}}}, r"unknown key 'measures.errors.N'"),
    ({"measures": {"errors": {"t_M": 1.5, "M": 0}}}, r"measures.errors.M = 0: must be an integer"),
    ({"measures": {"eoc": {}}}, r"measures.eoc = {}: needs measures.errors"),
    ({"measures": {"errors": {"t_M": 1.5}, "eoc": {"over": "tangential.epsilon"}}},
     r"measures.eoc.over = 'tangential.epsilon': must be a swept key"),
    ({"measures": {"error": {}}}, r"unknown key 'measures.error' \(did you mean 'errors'\?\)"),
    ({"set": {"curve.points": 8}}, r"sweep.curve.points = \[16, 32\]: is also in set"),
    ({"set": {"time.step": -1}}, r"time.step"),
    ({"table": [{"layout": "grid", "where": {"curve.points": 64}}]},
     r"table\[0\].where.curve.points = 64: is not a swept value"),
    ({"table": [{"layout": "eoc"}]}, r"table\[0\].layout = 'eoc': needs measures.eoc"),
    ({"table": [{"rows": "measure", "columns": "measure"}]},
     r"exactly one of rows and columns must be 'measure'"),
    ({"table": [{"rows": "curve.points", "measures": ["E_p1_q3"]}]},
     r"table\[0\].measures = 'E_p1_q3': is not a measure of this study \(did you mean"),
    ({"variants": {"values": {"a": {"curve.points": 8}}}}, r"is also in set or sweep"),
    ({"variants": {"column": "measure", "values": {"a": {}}}},
     r"variants.column = 'measure': is already a column"),
])
def test_bad_study_files_are_refused_before_any_run(tmp_path, base, change, message):
    base.update(change)
    write_study(tmp_path, base)
    with pytest.raises(CaseError, match=message):
        study.run_study(str(tmp_path), workers=1)
    assert not (tmp_path / "output").exists()


@pytest.mark.parametrize(("argv", "message"), [
    (["--workers", "0"], r"--workers = 0: must be >= 1"),
    (["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], r"applies to the local cluster"),
    (["--bogus"], r"unrecognized arguments: --bogus"),
])
def test_bad_arguments(tmp_path, base, argv, message):
    write_study(tmp_path, base)
    with pytest.raises(CaseError, match=message):
        study_command([str(tmp_path), *argv])


def test_a_changed_study_refuses_old_results_unless_forced(tmp_path, base):
    write_study(tmp_path, base)
    output = tmp_path / "output"
    output.mkdir()
    (output / "runs.csv").write_text("curve.points,status,message,steps,wall_time\n")
    (output / "study.json").write_text('{"fingerprint": "something-else"}')
    with pytest.raises(CaseError, match="holds results of a different study"):
        study.run_study(str(tmp_path))


def test_repository_studies_are_valid():
    for name, runs in [("table1-placements", 5), ("table2-5-eoc-affine", 20),
                       ("table6-discrepancy", 7)]:
        loaded = study.load_study(CASES / name)
        assert len(loaded.runs) == runs
        assert (CASES / name / "README.md").exists()


def test_table_1_study_values_are_static_defects(tmp_path):
    # In-process (no cluster): execute_run is the task body.
    loaded = study.load_study(CASES / "table1-placements")
    run = loaded.runs[0]
    data = study.execute_run(loaded.document, str(loaded.case_file), "case.yaml", run.overrides,
                             loaded.measures)
    assert data["status"] == "finished" and data["steps"] == 0
    assert 0 < data["measures"]["DL"] < 0.1 and 0 < data["measures"]["DA"] < 0.2
    assert not math.isnan(data["measures"]["DA"])


@pytest.mark.parametrize("path", sorted(CASES.glob("*/study.yaml")), ids=lambda p: p.parent.name)
def test_every_repository_study_loads(path):
    """Each study in cases/ passes its checks (each measure against its base case)."""
    loaded = study.load_study(path)
    assert loaded.runs, path
