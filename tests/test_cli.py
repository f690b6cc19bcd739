"""`flow run/check/new` in a subprocess; the output read back with pyvista, vtk and ParaView."""

from __future__ import annotations

import hashlib
import json
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import pyvista as pv
import yaml
from pvhelper import require_pvpython, run_pvpython
from test_case import BAD, make_case
from vtkmodules.util.numpy_support import vtk_to_numpy
from vtkmodules.vtkIOXML import vtkXMLPolyDataReader

import flow
from flow import cli
from flow.io import read_series

FLOW = Path(sys.executable).parent / "flow"
N = 24
CASE = f"""\
name: small
curve: {{type: fig3-left, points: {N}}}
time: {{end: 0.004, step: 1.0e-4}}
output: {{every: 0.001}}
"""
POINT_ARRAYS = {"curvature": 1, "tangential_velocity": 1, "local_length": 1,
                "relative_local_length": 1, "normal_velocity": 1, "tangent_angle": 1,
                "normal": 3}


def flow_cli(*args, cwd: Path, timeout: float = 180) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(FLOW), *map(str, args)], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, check=False)


def digest(directory: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(directory.iterdir()) if p.is_file()}


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """One small case run through the CLI: (case directory, completed process)."""
    root = tmp_path_factory.mktemp("cli")
    case = root / "small"
    case.mkdir()
    (case / "case.yaml").write_text(CASE)
    done = flow_cli("run", "small", "--quiet", cwd=root)
    assert done.returncode == 0, done.stderr
    return case, done


def pvd_entries(pvd: Path) -> list[tuple[float, str]]:
    root = ET.parse(pvd).getroot()
    return [(float(d.get("timestep")), d.get("file")) for d in root.iter("DataSet")]


def test_run_prints_one_summary_line(finished):
    _, done = finished
    assert re.fullmatch(r"finished: reached the end time t = 0.004 after 40 steps "
                        r"\(5 snapshots in .*output, [\d.]+ s\)\n", done.stdout)
    assert done.stderr == ""


def test_series_reads_back_with_vtk_xml_reader(finished):
    case, _ = finished
    entries = pvd_entries(case / "output" / "curve.pvd")
    times = [t for t, _ in entries]
    assert times == sorted(times) and len(set(times)) == len(times) == 5
    assert times[0] == 0.0 and times[-1] == pytest.approx(0.004, abs=1e-15)
    for t, file in entries:
        assert not Path(file).is_absolute()
        reader = vtkXMLPolyDataReader()
        reader.SetFileName(str(case / "output" / file))
        reader.Update()
        poly = reader.GetOutput()
        assert poly.GetNumberOfPoints() == N
        assert poly.GetNumberOfCells() == 1 and poly.GetNumberOfLines() == 1
        ids = poly.GetCell(0).GetPointIds()
        assert [ids.GetId(k) for k in range(ids.GetNumberOfIds())] == [*range(N), 0]
        points = vtk_to_numpy(poly.GetPoints().GetData())
        np.testing.assert_array_equal(points[:, 2], 0.0)
        for name, components in POINT_ARRAYS.items():
            array = poly.GetPointData().GetArray(name)
            assert array is not None, name
            assert array.GetNumberOfTuples() == N and array.GetNumberOfComponents() == components
            assert np.all(np.isfinite(vtk_to_numpy(array)))
        fields = poly.GetFieldData()
        assert vtk_to_numpy(fields.GetArray("time"))[0] == t
        for name in ("step", "length", "area"):
            assert fields.GetArray(name) is not None, name


def test_series_reads_back_with_pyvista(finished):
    case, _ = finished
    reader = pv.get_reader(str(case / "output" / "curve.pvd"))
    times = list(reader.time_values)
    assert times == [t for t, _ in pvd_entries(case / "output" / "curve.pvd")]
    reader.set_active_time_value(times[-1])
    mesh = reader.read()[0]
    assert mesh.n_points == N and mesh.n_cells == 1
    assert mesh.point_data["normal"].shape == (N, 3)
    for name in POINT_ARRAYS:
        assert len(mesh.point_data[name]) == N
    series = read_series(case)
    np.testing.assert_array_equal(series.points(-1), np.asarray(mesh.points)[:, :2])


def test_history_and_run_record_agree_with_the_series(finished):
    case, _ = finished
    out = case / "output"
    series = read_series(out / "curve.pvd")
    history = pd.read_csv(out / "history.csv")
    assert len(history) == len(series)
    np.testing.assert_array_equal(history["time"].to_numpy(), series.times)
    for i in range(len(series)):
        assert history["step"][i] == series.field(i, "step")
        assert history["length"][i] == series.field(i, "length")
        assert history["area"][i] == series.field(i, "area")
    record = json.loads((out / "run.json").read_text())
    assert record["status"] == "finished" and record["reason"] == "end"
    assert record["steps"] == series.field(-1, "step") == 40
    assert record["flow_version"] == flow.__version__
    assert record["snapshots"] == len(series)
    assert record["case"]["curve"] == {"type": "fig3-left", "closed": True, "points": N,
                                       "placement": "uniform", "embedded": True,
                                       "turning_number": None, "spacing": None}
    assert record["case"]["time"]["step"] == 1e-4
    resolved = yaml.safe_load((out / "case.yaml").read_text())
    assert resolved == record["case"]


def test_set_overrides_keys_for_one_run(tmp_path):
    make_case(tmp_path / "c", CASE)
    done = flow_cli("run", "c", "--set", "time.end=0.002", "--set", "curve.points=16",
                    cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    series = read_series(tmp_path / "c")
    assert series.points(0).shape == (16, 2)
    assert series.times[-1] == pytest.approx(0.002, abs=1e-15)
    record = json.loads((tmp_path / "c" / "output" / "run.json").read_text())
    assert record["case"]["curve"]["points"] == 16 and record["case"]["time"]["end"] == 0.002
    assert "points: 24" in (tmp_path / "c" / "case.yaml").read_text()  # the file is unchanged


def test_check_validates_only(tmp_path):
    make_case(tmp_path / "c", CASE)
    done = flow_cli("check", "c", "--set", "curve.points=30", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert re.fullmatch(r"c/case.yaml: ok \(N = 30, law curvature, tangential curvature-adjusted"
                        r", step 0.0001, end 0.004\)\n", done.stdout)
    assert not (tmp_path / "c" / "output").exists()


def test_new_writes_a_starter_case_that_checks_and_runs(tmp_path):
    done = flow_cli("new", "mycase", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    text = (tmp_path / "mycase" / "case.yaml").read_text()
    assert text.startswith("# A flow case")
    assert flow_cli("check", "mycase", cwd=tmp_path).returncode == 0
    run = flow_cli("run", "mycase", "--set", "time.end=0.001", "--set", "curve.points=32",
                   cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert len(read_series(tmp_path / "mycase")) >= 2
    again = flow_cli("new", "mycase", cwd=tmp_path)
    assert again.returncode == 2
    assert again.stderr == "flow: error: mycase/case.yaml: already exists; choose another name\n"
    assert (tmp_path / "mycase" / "case.yaml").read_text() == text


def test_refuses_to_overwrite_without_force(tmp_path, finished):
    case, _ = finished
    before = digest(case / "output")
    done = flow_cli("run", case, cwd=tmp_path)
    assert done.returncode == 2
    assert re.fullmatch(r"flow: error: .*case.yaml: output = '.*output': already holds a run: use "
                        r"--force to replace it or --resume to continue it\n", done.stderr)
    assert digest(case / "output") == before


def test_force_replaces_and_output_dir_redirects(tmp_path):
    make_case(tmp_path / "c", CASE)
    assert flow_cli("run", "c", "--set", "time.end=0.002", cwd=tmp_path).returncode == 0
    done = flow_cli("run", "c", "--force", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert len(read_series(tmp_path / "c")) == 5
    elsewhere = tmp_path / "elsewhere" / "run1"
    done = flow_cli("run", "c", "--output", elsewhere, "--set", "time.end=0.001", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert len(read_series(elsewhere / "curve.pvd")) == 2
    assert len(read_series(tmp_path / "c")) == 5  # the default output is untouched


def test_output_must_not_be_the_case_directory(tmp_path):
    make_case(tmp_path / "c", CASE)
    done = flow_cli("run", "c", "--output", "c", "--force", cwd=tmp_path)
    assert done.returncode == 2
    assert "is the case directory or contains it" in done.stderr
    assert (tmp_path / "c" / "case.yaml").exists()


# The bad-input catalogue through the CLI: in-process (all of it) and in a subprocess (a sample).
@pytest.mark.parametrize(("text", "message"), [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_case_in_process(tmp_path, monkeypatch, capsys, text, message):
    case = make_case(tmp_path / "c", text)
    (case / "output").mkdir()
    (case / "output" / "run.json").write_text("{}")
    (case / "output" / "curve.pvd").write_text("earlier")
    monkeypatch.chdir(tmp_path)
    code = cli.main(["run", "c", "--force"])
    out, err = capsys.readouterr()
    assert code == 2
    assert out == ""
    assert re.fullmatch(r"flow: error: c/case\.yaml: " + message + r".*\n", err), err
    assert sorted(p.name for p in (case / "output").iterdir()) == ["curve.pvd", "run.json"]
    assert (case / "output" / "curve.pvd").read_text() == "earlier"


SAMPLE = ["syntax-flow", "empty-file", "top-list", "unknown-in-section", "string-for-number",
          "nan", "points-huge", "expr-import", "figure-eight", "file-coincident",
          "image-not-an-image", "output-up", "missing-case-file"]


@pytest.mark.parametrize("name", SAMPLE)
def test_bad_case_in_subprocess(tmp_path, name):
    text, message = next(b[1:] for b in BAD if b[0] == name)
    make_case(tmp_path / "c", text)
    done = flow_cli("run", "c", cwd=tmp_path, timeout=60)
    assert done.returncode == 2
    assert done.stdout == ""
    assert re.fullmatch(r"flow: error: c/case\.yaml: " + message + r".*\n", done.stderr)
    assert "Traceback" not in done.stderr
    assert not (tmp_path / "c" / "output").exists()
    assert not (tmp_path / "PWNED").exists() and not (tmp_path / "c" / "PWNED").exists()


def test_debug_shows_the_traceback(tmp_path):
    make_case(tmp_path / "c", "time: {end: -1}\n")
    for args in (["--debug", "run", "c"], ["run", "c", "--debug"]):
        done = flow_cli(*args, cwd=tmp_path)
        assert done.returncode == 2
        assert "Traceback (most recent call last)" in done.stderr
        assert done.stderr.endswith("flow: error: c/case.yaml: time.end = -1: must be >= 0\n")


@pytest.mark.parametrize(("args", "message"), [
    (["run", "c", "--set", "time.end"],
     "flow: error: --set: 'time.end' must be KEY=VALUE, e.g. time.end=0.5\n"),
    (["run", "nowhere"], "flow: error: nowhere: no such case directory or case file\n"),
    (["check", "empty"], "flow: error: empty/case.yaml: file not found: a case directory must "
                         "hold case.yaml\n"),
    (["run", "c", "--resume"], None),
])
def test_bad_command_lines(tmp_path, args, message):
    make_case(tmp_path / "c", CASE)
    (tmp_path / "empty").mkdir()
    done = flow_cli(*args, cwd=tmp_path)
    assert done.returncode == 2
    if message is None:
        assert re.fullmatch(r"flow: error: c/case.yaml: output = '.*': has no earlier run to "
                            r"resume \(no curve.pvd\): run without --resume\n", done.stderr)
    else:
        assert done.stderr == message
    assert not (tmp_path / "c" / "output").exists()


PV_SCRIPT = r"""
import json, sys
from paraview import servermanager
from paraview.simple import PVDReader
reader = PVDReader(FileName=sys.argv[1])
reader.UpdatePipelineInformation()
times = [float(t) for t in reader.TimestepValues]
reader.UpdatePipeline(time=times[-1])
data = servermanager.Fetch(reader)
def values(name):
    a = data.GetPointData().GetArray(name)
    return None if a is None else [a.GetTuple(i)[0] for i in range(a.GetNumberOfTuples())]
print("RESULT " + json.dumps({
    "times": times, "n_points": data.GetNumberOfPoints(), "n_cells": data.GetNumberOfCells(),
    "step": data.GetFieldData().GetArray("step").GetValue(0),
    "curvature": values("curvature"), "tangential_velocity": values("tangential_velocity"),
    "local_length": values("local_length")}))
"""


@pytest.mark.paraview
def test_paraview_opens_a_cli_run(finished):
    require_pvpython()
    case, _ = finished
    done = run_pvpython(PV_SCRIPT, case / "output" / "curve.pvd", timeout=180)
    assert done.returncode == 0, done.stdout + done.stderr
    line = next(x for x in done.stdout.splitlines() if x.startswith("RESULT "))
    result = json.loads(line.removeprefix("RESULT "))
    series = read_series(case)
    assert result["times"] == series.times.tolist()
    assert result["n_points"] == N and result["n_cells"] == 1
    assert result["step"] == series.field(-1, "step")
    for name in ("curvature", "tangential_velocity", "local_length"):
        np.testing.assert_array_equal(result[name], series.point_array(-1, name), err_msg=name)


def test_bench_and_study_take_their_own_leading_options(capsys):
    """`flow bench --json ...` reaches flow.bench (argparse alone would refuse `--json`)."""
    import json

    from flow.cli import main

    assert main(["bench", "--sizes", "64", "--steps", "200", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [row["N"] for row in rows] == [64] and rows[0]["steps"] == 200
    with pytest.raises(SystemExit) as info:
        main(["study", "--help"])
    assert info.value.code == 0
    assert "--scheduler" in capsys.readouterr().out


# ------------------------------------------------------------------ the CLI explains itself

@pytest.mark.parametrize("command", ["run", "check", "new"])
def test_every_command_and_option_has_a_help_text(command):
    parser = cli._parser()
    sub = next(a for a in parser._actions if isinstance(a, __import__("argparse")._SubParsersAction))
    helps = {choice.dest: choice.help for choice in sub._choices_actions}
    assert helps[command] and len(helps[command]) > 20
    command_parser = sub.choices[command]
    assert command_parser.description and len(command_parser.description) > 40
    for action in command_parser._actions:
        assert action.help, (command, action.dest)


def test_run_help_shows_a_description_two_examples_and_the_exit_codes(tmp_path):
    done = flow_cli("run", "--help", cwd=tmp_path)
    assert done.returncode == 0
    text = done.stdout
    assert "Validate CASE" in text
    examples = text.split("examples:")[1].split("exit codes:")[0]
    assert examples.count("flow run ") >= 2
    for code in ("0 ", "2 ", "3 ", "4 ", "130", "143"):
        assert f"  {code}" in text.split("exit codes:")[1], code


def test_python_dash_m_flow_and_the_version_flag(tmp_path):
    from flow import __version__

    for args in (["-m", "flow", "-V"], ["-m", "flow", "--version"]):
        done = subprocess.run([sys.executable, *args], capture_output=True, text=True,
                              cwd=tmp_path, check=False)
        assert done.returncode == 0 and done.stdout.strip() == f"flow {__version__}"
    done = subprocess.run([sys.executable, "-m", "flow", "--help"], capture_output=True,
                          text=True, cwd=tmp_path, check=False)
    assert done.returncode == 0 and "exit codes:" in done.stdout


def test_force_with_resume_is_refused_in_one_line(tmp_path):
    (tmp_path / "c").mkdir()
    (tmp_path / "c" / "case.yaml").write_text(CASE)
    done = flow_cli("run", "c", "--force", "--resume", cwd=tmp_path)
    assert done.returncode == 2
    assert done.stderr.strip().count("\n") == 0
    assert re.match(r"flow: error: --force: and --resume exclude each other", done.stderr)
    assert not (tmp_path / "c" / "output").exists()


@pytest.mark.parametrize(("value", "rule"), [("time.step=-1", "time.step = -1: must be > 0"),
                                              ("curve.points=2", "curve.points = 2: must be >= 3"),
                                              ("velocity.w=foo", "")])
def test_a_set_error_names_set_not_the_case_file(tmp_path, value, rule):
    (tmp_path / "c").mkdir()
    (tmp_path / "c" / "case.yaml").write_text(CASE)
    done = flow_cli("check", "c", "--set", value, cwd=tmp_path)
    assert done.returncode == 2
    assert done.stderr.startswith("flow: error: --set: "), done.stderr
    assert rule in done.stderr


def test_a_resume_of_a_finished_run_says_it_is_finished(finished):
    case, _ = finished
    done = flow_cli("run", case.name, "--resume", cwd=case.parent)
    assert done.returncode == 0
    assert done.stdout.startswith("finished: nothing to resume")
    assert "already finished" in done.stdout


def test_progress_lines_when_stderr_is_a_file(tmp_path):
    """Not a terminal: one plain line every few seconds (no carriage returns; the interval,
    5 s by default, shortened here through $FLOW_PROGRESS_SECONDS)."""
    (tmp_path / "c").mkdir()
    (tmp_path / "c" / "case.yaml").write_text(
        "curve: {type: fig3-left, points: 200}\ntime: {end: 0.05, step: 1.0e-7}\n")
    log = tmp_path / "stderr.txt"
    env = {**__import__("os").environ, "FLOW_PROGRESS_SECONDS": "0.2"}
    with open(log, "w") as err:
        done = subprocess.run([str(FLOW), "run", "c"], cwd=tmp_path, stdout=subprocess.PIPE,
                              stderr=err, text=True, timeout=600, check=False, env=env)
    assert done.returncode == 0
    text = log.read_text()
    lines = [line for line in text.splitlines() if line.startswith("flow: t = ")]
    assert len(lines) >= 2, text
    assert "\r" not in text
    assert re.search(r"flow: t = [0-9.e-]+  step \d+ +[0-9.]+ %  ETA", lines[-1]), lines


def test_the_eta_is_the_rate_since_progress_began_not_since_the_start(monkeypatch, capsys):
    """A first step after a 10 s compile, then 10 % in 1 s: 9 s to go (not 99 s, nor an ETA
    of years from the first step's fraction of a per mille)."""
    import types

    from flow import runner

    clock = [0.0]
    monkeypatch.setattr(runner, "_time", types.SimpleNamespace(perf_counter=lambda: clock[0]))
    progress = runner.Progress(1.0, 0.0, enabled=True, interactive=False, interval=0.0)
    for now, t in ((10.0, 1e-5), (10.5, 0.005), (11.0, 0.1)):
        clock[0] = now
        progress.update(t, int(t * 1e5))
    lines = capsys.readouterr().err.splitlines()
    assert lines[0] == "flow: t = 1e-05  step 1    0.0 %"
    assert lines[1] == "flow: t = 0.005  step 500    0.5 %"
    assert lines[2] == "flow: t = 0.1  step 10000   10.0 %  ETA    9.0 s"


@pytest.mark.parametrize("steps", [7, 23])
def test_reaching_max_steps_is_stopped_with_exit_code_4_and_resumes(tmp_path, steps):
    case = tmp_path / "small"
    case.mkdir()
    (case / "case.yaml").write_text(CASE)
    done = flow_cli("run", "small", "--quiet", "--set", f"time.max_steps={steps}", cwd=tmp_path)
    assert done.returncode == 4, done.stderr
    assert done.stderr.startswith(f"stopped: stopped at the maximum of {steps} steps "
                                  "(time.max_steps)")
    record = json.loads((case / "output" / "run.json").read_text())
    assert (record["status"], record["reason"], record["steps"]) == ("stopped", "max-steps", steps)
    assert read_series(case).field(-1, "step") == steps
    again = flow_cli("run", "small", "--quiet", "--resume", "--set", f"time.max_steps={steps}",
                     cwd=tmp_path)
    assert again.returncode == 2 and "resume with a larger time.max_steps" in again.stderr
    done = flow_cli("run", "small", "--quiet", "--resume", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert read_series(case).field(-1, "step") == 40


@pytest.mark.parametrize(("argv", "code"), [(["-V"], 0), (["check", "/nonexistent/case"], 2),
                                            (["--help"], 0), (["--no-such-option"], 2)])
def test_the_quick_exit_keeps_the_status_the_output_and_the_exit_handlers(argv, code):
    """`flow` (cli.entry) ends without the interpreter's teardown, after what CPython's exit
    does first: the threads of a pool end, a non-daemon thread finishes, atexit handlers run,
    the streams are flushed."""
    script = ("import atexit, sys, threading, time\n"
              "atexit.register(lambda: print('atexit ran'))\n"
              "threading.Thread(target=lambda: (time.sleep(0.2), print('thread done'))).start()\n"
              "from concurrent.futures import ThreadPoolExecutor\n"
              "ThreadPoolExecutor(2).submit(time.sleep, 0.01).result()  # idle pool threads\n"
              f"sys.argv = ['flow', *{argv!r}]\n"
              "from flow.cli import entry\n"
              "entry()\n"
              "print('not reached')\n")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=120, check=False)
    assert done.returncode == code, done.stderr
    lines = done.stdout.splitlines()
    assert "not reached" not in lines
    assert lines.index("thread done") < lines.index("atexit ran")  # CPython's order
    if argv == ["-V"]:
        assert lines[0] == f"flow {flow.__version__}"
    if code == 2:
        assert done.stderr.strip()  # the one-line error made it out
