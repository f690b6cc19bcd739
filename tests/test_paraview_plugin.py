"""flow/paraview/flow_plugin.py in the real ParaView (Debian's pvpython 5.11).

The plugin is loaded in pvpython the three ways its docstring gives; a case directory is opened
through ``case.yaml``, ``output/run.json`` and ``output/case.yaml``, and what ParaView sees is
compared with the files as flow's own reader reads them: the time steps, the curve at the last
time, the edges as cells with their cell data, the history as a table, the run record in field
data. A hand-made output in the several-curves layout (edges.pvd, curves.csv, events.csv) is read
the same way. A case without output, or with output older than its case file, is reported, not
fatal; the Run button runs flow and the reader then sees the new series.
"""

from __future__ import annotations

import ast
import csv
import json
import os
import shutil
import subprocess
import sys
from itertools import pairwise
from pathlib import Path

import numpy as np
import pytest
from flowhelper import run_flow, run_new_case
from pvhelper import clean_environment, require_pvpython, run_pvpython, run_with_display
from vtkmodules.util.numpy_support import numpy_to_vtk, numpy_to_vtkIdTypeArray
from vtkmodules.vtkCommonCore import vtkPoints
from vtkmodules.vtkCommonDataModel import vtkCellArray, vtkPolyData
from vtkmodules.vtkIOXML import vtkXMLPolyDataWriter

import flow

pytestmark = pytest.mark.paraview

ROOT = Path(__file__).resolve().parents[1]
PLUGIN_DIR = ROOT / "flow" / "paraview"
PLUGIN = PLUGIN_DIR / "flow_plugin.py"
STARTUP = PLUGIN_DIR / "startup"
FLOW_EXECUTABLE = Path(sys.executable).with_name("flow")
CASE_YAML = """\
curve: {type: fig3-left, points: 24}
velocity: {law: curvature}
time: {end: 0.01}
output: {every: 0.002}
"""
PORTS = ["curve", "edges", "history", "curves", "events"]

# Loads the plugin, opens argv[1]'s "file" with FlowCaseReader (optionally pressing Run first)
# and prints one JSON line describing every output port at the last time.
PROBE = r"""
import json
import os
import sys

job = json.loads(sys.argv[1])
if job["load"] == "import":
    sys.path.insert(0, job["plugin_dir"])
    import flow_plugin
from paraview.simple import *
from paraview import servermanager as sm
if job["load"] in ("import", "plain"):
    LoadPlugin(os.path.join(job["plugin_dir"], "flow_plugin.py"), ns=globals())
else:  # "auto": PV_PLUGIN_PATH loaded it as ParaView started
    from paraview.simple import FlowCaseReader

def values(array):
    if array is None:
        return None
    if array.IsA("vtkStringArray"):
        return [array.GetValue(i) for i in range(array.GetNumberOfValues())]
    if array.GetNumberOfComponents() == 1:
        return [array.GetTuple1(i) for i in range(array.GetNumberOfTuples())]
    return [list(array.GetTuple(i)) for i in range(array.GetNumberOfTuples())]

def arrays(data):
    return {data.GetAbstractArray(i).GetName(): values(data.GetAbstractArray(i))
            for i in range(data.GetNumberOfArrays())}

def describe(reader):
    times = reader.TimestepValues
    times = [float(t) for t in times] if hasattr(times, "__len__") else (
        [] if times is None else [float(times)])
    t = times[-1] if times else 0.0
    reader.UpdatePipeline(t)
    ports = []
    for port in range(5):
        # Fetch asks for no time of its own: ForceTime asks for t, as a ParaView view does.
        forced = ForceTime(Input=OutputPort(reader, port), ForcedTime=t, IgnorePipelineTime=1)
        data = sm.Fetch(forced)
        Delete(forced)
        item = {"class": data.GetClassName(), "field": {k: v[0] for k, v in
                                                          arrays(data.GetFieldData()).items()}}
        if data.IsA("vtkPolyData"):
            cells = []
            for c in range(data.GetNumberOfCells()):
                cell = data.GetCell(c)
                cells.append([cell.GetPointId(k) for k in range(cell.GetNumberOfPoints())])
            item.update(points=[list(data.GetPoint(i)) for i in range(data.GetNumberOfPoints())],
                        cells=cells, cell_data=arrays(data.GetCellData()),
                        point_data=sorted(arrays(data.GetPointData())))
        else:
            item["columns"] = {data.GetColumnName(k): values(data.GetColumn(k))
                               for k in range(data.GetNumberOfColumns())}
        ports.append(item)
    return {"times": times, "ports": ports}

reader = FlowCaseReader(FileName=job["file"])
reader.UpdatePipelineInformation()
result = {"before": describe(reader)}
if job.get("run"):
    if job.get("executable"):
        reader.FlowExecutable = job["executable"]
    reader.RunArguments = job.get("arguments", "")
    reader.InvokeCommand("Run")
    reader.UpdatePipelineInformation()
    result["after"] = describe(reader)
opened = OpenDataFile(job["file"])
result["open_data_file"] = opened.GetXMLName() if opened is not None else None
print("RESULT " + json.dumps(result))
"""


def probe(tmp_path: Path, file: Path, *, load: str = "import", env: dict | None = None,
          **job) -> tuple[dict, subprocess.CompletedProcess[str]]:
    """Run PROBE in pvpython on ``file``; return its RESULT and the finished process."""
    require_pvpython()
    job = {"plugin_dir": str(PLUGIN_DIR), "file": str(file), "load": load, **job}
    done = run_pvpython(PROBE, json.dumps(job), workdir=tmp_path, timeout=240, env=env)
    assert done.returncode == 0, f"pvpython: exit {done.returncode}\n{done.stdout}\n{done.stderr}"
    lines = [line for line in done.stdout.splitlines() if line.startswith("RESULT ")]
    assert len(lines) == 1, f"no RESULT line:\n{done.stdout}\n{done.stderr}"
    return json.loads(lines[0].removeprefix("RESULT ")), done


def new_case(directory: Path) -> Path:
    directory.mkdir(parents=True)
    (directory / "case.yaml").write_text(CASE_YAML, encoding="utf-8")
    return directory


@pytest.fixture(scope="module")
def case(tmp_path_factory) -> Path:
    return run_new_case(tmp_path_factory.mktemp("plugin") / "small", CASE_YAML)


def read_csv(path: Path) -> dict[str, list[str]]:
    with path.open(encoding="utf-8", newline="") as f:
        rows = list(csv.reader(f))
    return {name: [r[k] for r in rows[1:]] for k, name in enumerate(rows[0])}


# -- loading ---------------------------------------------------------------------------------

def test_plugin_imports_nothing_from_flow_or_the_virtualenv():
    """ParaView's Python is Debian's: the plugin may use the standard library, paraview, VTK
    and (optionally, guarded) yaml only."""
    allowed = {"bisect", "csv", "inspect", "json", "math", "os", "shlex", "shutil",
               "subprocess", "xml", "paraview", "vtkmodules", "yaml"}
    for path in [PLUGIN, STARTUP / "usercustomize.py"]:
        tree = ast.parse(path.read_text(encoding="utf-8"))
        names = {alias.name.split(".")[0] for node in ast.walk(tree)
                 if isinstance(node, ast.Import) for alias in node.names}
        names |= {node.module.split(".")[0] for node in ast.walk(tree)
                  if isinstance(node, ast.ImportFrom) and node.module}
        assert names <= allowed, f"{path.name} imports {sorted(names - allowed)}"


@pytest.mark.parametrize("load", ["import", "plain", "auto"])
def test_plugin_loads_in_pvpython(case, tmp_path, load):
    """``import flow_plugin`` + LoadPlugin; LoadPlugin with PYTHONPATH=startup; PV_PLUGIN_PATH."""
    env = {"PYTHONPATH": str(STARTUP)} if load in ("plain", "auto") else {}
    if load == "auto":
        env["PV_PLUGIN_PATH"] = str(PLUGIN_DIR)
    result, _ = probe(tmp_path, case / "case.yaml", load=load, env=env)
    assert result["before"]["ports"][0]["field"]["flow_state"] == "ok"
    # File > Open / OpenDataFile choose this reader for case.yaml and run.json.
    assert result["open_data_file"] == "FlowCaseReader"


def test_plain_loadplugin_needs_the_getargspec_fix_exactly_when_python_lacks_it(tmp_path):
    """Why flow/paraview/startup exists: ParaView 5.11.0 cannot load a Python plugin on a Python
    without inspect.getargspec (3.11+, Debian 12). Where pvpython's Python has it, plain
    LoadPlugin works and the fix does nothing."""
    require_pvpython()
    script = ("import inspect\n"
              "print('HAS', hasattr(inspect, 'getargspec'))\n"
              "from paraview.simple import *\n"
              "try:\n"
              f"    LoadPlugin({str(PLUGIN)!r}, ns=globals())\n"
              "    print('LOADED', 'FlowCaseReader' in globals())\n"
              "except RuntimeError as exc:\n"
              "    print('FAILED', exc)\n")
    done = run_pvpython(script, workdir=tmp_path, timeout=120)
    assert done.returncode == 0, done.stderr
    if "HAS False" in done.stdout:
        assert "FAILED Problem loading plugin" in done.stdout, done.stdout
        assert "cannot import name 'getargspec'" in done.stderr, done.stderr
    else:
        assert "HAS True" in done.stdout and "LOADED True" in done.stdout, done.stdout


# -- a run of one curve --------------------------------------------------------------------

@pytest.mark.parametrize("opened", ["case.yaml", "output/run.json", "output/case.yaml"])
def test_case_directory_opens_with_series_edges_history_and_run_record(case, tmp_path, opened):
    result, _ = probe(tmp_path, case / opened)
    seen = result["before"]
    series = flow.read_series(case)
    assert seen["times"] == list(series.times)  # the PVD's timesteps, bit for bit

    curve, edges, history, curves, events = seen["ports"]
    x = series.points(-1)
    n = len(x)
    points = np.array(curve["points"])
    np.testing.assert_array_equal(points[:, :2], x)
    assert curve["cells"] == [[*range(n), 0]]  # today's output: one closed polyline

    # Edges: one 2-point cell per edge, edge i joining points i-1 and i (Section 5), with the
    # per-edge quantities as cell data equal to those of the last edges_*.vtp.
    assert edges["cells"] == [[(i - 1) % n, i] for i in range(n)]
    written = _cell_arrays(max((case / "output").glob("edges_*.vtp")))
    for name in ("edge_length", "edge_curvature", "edge_normal_velocity"):
        np.testing.assert_array_equal(edges["cell_data"][name], written[name], err_msg=name)
    np.testing.assert_allclose(edges["cell_data"]["edge_length"],
                               np.linalg.norm(x - np.roll(x, 1, axis=0), axis=1), rtol=1e-12)
    assert edges["cell_data"]["curve_id"] == [0.0] * n

    # The history table: the CSV's columns, values bit for bit.
    expected = read_csv(case / "output" / "history.csv")
    assert list(history["columns"]) == list(expected)
    for name in ("time", "length", "area"):
        assert history["columns"][name] == [float(v) for v in expected[name]], name
    assert history["columns"]["step"] == [int(v) for v in expected["step"]]
    expected = read_csv(case / "output" / "curves.csv")
    assert curves["columns"]["curve_id"] == [int(v) for v in expected["curve_id"]]
    assert curves["columns"]["area"] == [float(v) for v in expected["area"]]
    assert list(events["columns"]) == ["time", "step", "event", "parents", "children", "x1",
                                       "x2"]  # written, no event in a run of one curve

    record = json.loads((case / "output" / "run.json").read_text())
    for port in seen["ports"]:
        field = port["field"]
        assert field["flow_state"] == "ok" and field["flow_notice"] == ""
        assert field["flow_status"] == record["status"] == "finished"
        assert field["flow_message"] == record["message"]
        assert field["flow_law"] == "curvature"
        assert field["case.curve.points"] == 24
        assert field["case.tangential.epsilon"] == record["case"]["tangential"]["epsilon"]
        assert field["flow_output"] == str(case / "output")
        assert field["flow_case_file"] == str(case / "case.yaml")


def _cell_arrays(path: Path) -> dict[str, np.ndarray]:
    import pyvista as pv

    mesh = pv.read(path)
    return {name: np.asarray(mesh.cell_data[name]) for name in mesh.cell_data}


def test_case_without_output_is_reported_not_fatal(tmp_path):
    directory = new_case(tmp_path / "fresh")
    result, done = probe(tmp_path, directory / "case.yaml", run=True,
                         executable=str(tmp_path / "no-such-flow"))
    before = result["before"]
    assert before["times"] == []
    for port in before["ports"]:
        assert port["field"]["flow_state"] == "no output"
        assert "no output yet" in port["field"]["flow_notice"]
        assert "press Run" in port["field"]["flow_notice"]
    assert before["ports"][0]["cells"] == [] and before["ports"][2]["columns"] == {}
    assert "no output yet" in done.stderr  # the warning ParaView shows in Output Messages
    # Run with a flow executable that does not exist says so and changes nothing.
    after = result["after"]
    assert after["times"] == []
    assert "cannot run: no flow executable" in after["ports"][0]["field"]["flow_run"]


def test_output_older_than_case_file_is_reported(case, tmp_path):
    stale = tmp_path / "stale"
    shutil.copytree(case, stale)
    written = max((stale / "output" / n).stat().st_mtime for n in ("run.json", "curve.pvd"))
    os.utime(stale / "case.yaml", (written + 60.0, written + 60.0))
    result, done = probe(tmp_path, stale / "case.yaml")
    field = result["before"]["ports"][0]["field"]
    assert field["flow_state"] == "stale"
    assert "was changed after its output" in field["flow_notice"]
    assert "was changed after its output" in done.stderr
    # The old series is still shown.
    assert result["before"]["times"] == list(flow.read_series(case).times)


@pytest.mark.parametrize("how", ["property", "environment"])
def test_run_button_runs_flow_and_reloads(tmp_path, how):
    assert FLOW_EXECUTABLE.exists(), FLOW_EXECUTABLE
    directory = new_case(tmp_path / "to-run")
    env = {"FLOW_EXECUTABLE": str(FLOW_EXECUTABLE)} if how == "environment" else {}
    job = {"executable": str(FLOW_EXECUTABLE)} if how == "property" else {}
    result, _ = probe(tmp_path, directory / "case.yaml", run=True, env=env,
                      arguments="--set time.end=0.004", **job)
    assert result["before"]["times"] == []
    after = result["after"]
    series = flow.read_series(directory)
    assert series.times[-1] == pytest.approx(0.004)
    assert after["times"] == list(series.times)
    field = after["ports"][0]["field"]
    assert field["flow_state"] == "ok", field["flow_notice"]
    assert ": exit 0: finished" in field["flow_run"]
    assert "--set time.end=0.004" in field["flow_run"]
    np.testing.assert_array_equal(np.array(after["ports"][0]["points"])[:, :2],
                                  series.points(-1))


@pytest.mark.parametrize("yaml_in_paraview", [True, False])
def test_output_directory_named_in_the_case_is_found(tmp_path, yaml_in_paraview):
    """``output.directory: results``: read from the case file with PyYAML; without it (Debian's
    python3-paraview does not depend on python3-yaml) the run's directory is looked for."""
    directory = tmp_path / "named"
    directory.mkdir()
    (directory / "case.yaml").write_text(
        CASE_YAML.replace("output: {every: 0.002}", "output: {every: 0.002, directory: results}"),
        encoding="utf-8")
    proc = run_flow("run", str(directory), "--quiet", "--set", "time.end=0.004")
    assert proc.returncode == 0, proc.stderr
    env = {}
    if not yaml_in_paraview:
        hide = tmp_path / "no-yaml"
        hide.mkdir()
        (hide / "yaml.py").write_text('raise ImportError("hidden by a test")\n', encoding="utf-8")
        env["PYTHONPATH"] = str(hide)
    result, _ = probe(tmp_path, directory / "case.yaml", env=env)
    field = result["before"]["ports"][0]["field"]
    assert field["flow_output"] == str(directory / "results")
    assert result["before"]["times"] == list(flow.read_series(directory / "results").times)


# -- the several-curves layout ---------------------------------------------------------------

def _write_vtp(path: Path, x: np.ndarray, cells: list[list[int]], cell_data: dict,
               field_data: dict) -> None:
    poly = vtkPolyData()
    points = vtkPoints()
    xyz = np.zeros((len(x), 3))
    xyz[:, :2] = x
    points.SetData(numpy_to_vtk(xyz, deep=True))
    poly.SetPoints(points)
    offsets = np.cumsum([0] + [len(c) for c in cells]).astype(np.int64)
    lines = vtkCellArray()
    lines.SetData(numpy_to_vtkIdTypeArray(offsets, deep=True),
                  numpy_to_vtkIdTypeArray(np.concatenate(cells).astype(np.int64), deep=True))
    poly.SetLines(lines)
    for target, arrays in ((poly.GetCellData(), cell_data), (poly.GetFieldData(), field_data)):
        for name, values in arrays.items():
            array = numpy_to_vtk(np.ascontiguousarray(values), deep=True)
            array.SetName(name)
            target.AddArray(array)
    writer = vtkXMLPolyDataWriter()
    writer.SetInputData(poly)
    writer.SetFileName(str(path))
    assert writer.Write() == 1


def _pvd(path: Path, entries: list[tuple[float, str]]) -> None:
    lines = "".join(f'    <DataSet timestep="{t!r}" group="" part="0" file="{f}"/>\n'
                    for t, f in entries)
    path.write_text('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n'
                    f"  <Collection>\n{lines}  </Collection>\n</VTKFile>\n", encoding="utf-8")


def several_curves_output(out: Path) -> dict:
    """An output directory in the data model of notes/data-model.md: two closed curves (an outer
    ccw square and a cw hole), then one curve after the hole vanished."""
    out.mkdir(parents=True)
    square = np.array([[0, 0], [4, 0], [4, 4], [0, 4]], float)
    hole = np.array([[1, 1], [1, 2], [2, 2], [2, 1]], float)  # clockwise
    frames = [(0.0, [square, hole], [0, 1]), (0.25, [0.9 * square], [0])]
    curve_entries, edge_entries, expected = [], [], []
    for k, (t, curves, ids) in enumerate(frames):
        x = np.vstack(curves)
        offsets = np.cumsum([0] + [len(c) for c in curves])
        cells = [[*range(a, b), a] for a, b in pairwise(offsets)]
        edges = [[a + (i - 1) % (b - a), a + i] for a, b in pairwise(offsets)
                 for i in range(b - a)]
        edge_ids = [ids[c] for c, (a, b) in enumerate(pairwise(offsets))
                    for _ in range(b - a)]
        lengths = [float(np.linalg.norm(x[j] - x[i])) for i, j in edges]
        field = {"TimeValue": np.array([t]), "time": np.array([t]), "step": np.array([k])}
        _write_vtp(out / f"curve_{k:06d}.vtp", x, cells,
                   {"curve_id": np.array(ids, np.int64)}, field)
        _write_vtp(out / f"edges_{k:06d}.vtp", x, edges,
                   {"edge_length": np.array(lengths), "curve_id": np.array(edge_ids, np.int64)},
                   field)
        curve_entries.append((t, f"curve_{k:06d}.vtp"))
        edge_entries.append((t, f"edges_{k:06d}.vtp"))
        expected.append({"cells": cells, "edges": edges, "edge_ids": edge_ids,
                         "lengths": lengths, "ids": ids})
    _pvd(out / "curve.pvd", curve_entries)
    _pvd(out / "edges.pvd", edge_entries)
    (out / "history.csv").write_text("time,step,length,area,curves\n0.0,0,20.0,12.0,2\n"
                                     "0.25,1,14.4,12.96,1\n", encoding="utf-8")
    (out / "curves.csv").write_text("time,step,curve_id,points,closed,length,area\n"
                                    "0.0,0,0,4,1,16.0,16.0\n0.0,0,1,4,1,4.0,-1.0\n"
                                    "0.25,1,0,4,1,14.4,12.96\n", encoding="utf-8")
    (out / "events.csv").write_text("time,step,event,parents,children,x1,x2\n"
                                    "0.25,1,vanish,1,,,\n", encoding="utf-8")
    (out / "run.json").write_text(json.dumps({"status": "finished", "reason": "end",
                                              "message": "made by a test",
                                              "case": {"velocity": {"law": "curvature"}}}))
    return {"times": [f[0] for f in frames], "frames": expected}


def test_several_curves_output_reads_curves_edges_and_tables(tmp_path):
    made = several_curves_output(tmp_path / "many" / "output")
    result, _ = probe(tmp_path, tmp_path / "many" / "output" / "run.json")
    seen = result["before"]
    assert seen["times"] == made["times"]
    last = made["frames"][-1]
    curve, edges, history, curves, events = seen["ports"]
    assert curve["cells"] == last["cells"]
    assert curve["cell_data"]["curve_id"] == last["ids"]
    assert edges["cells"] == last["edges"]  # from edges.pvd, not rebuilt from field data
    assert edges["cell_data"]["curve_id"] == last["edge_ids"]
    np.testing.assert_allclose(edges["cell_data"]["edge_length"], last["lengths"])
    assert history["columns"]["curves"] == [2, 1]
    assert curves["columns"]["curve_id"] == [0, 1, 0]
    assert curves["columns"]["area"] == [16.0, -1.0, 12.96]
    assert events["columns"]["event"] == ["vanish"]
    assert events["columns"]["parents"] == [1]
    assert curve["field"]["flow_state"] == "ok"
    assert curve["field"]["flow_case_file"] == ""  # no case.yaml next to this output


def test_several_curves_first_time_has_both_curves(tmp_path):
    """The time steps are used: at t = 0 the hole is there (two cells, two ids)."""
    made = several_curves_output(tmp_path / "many" / "output")
    script = PROBE.replace("t = times[-1] if times else 0.0", "t = times[0] if times else 0.0")
    assert script != PROBE
    require_pvpython()
    job = {"plugin_dir": str(PLUGIN_DIR), "file": str(tmp_path / "many" / "output" / "run.json"),
           "load": "import"}
    done = run_pvpython(script, json.dumps(job), workdir=tmp_path, timeout=240)
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout.split("RESULT ", 1)[1])
    curve, edges = result["before"]["ports"][:2]
    first = made["frames"][0]
    assert curve["cells"] == first["cells"] and curve["cell_data"]["curve_id"] == [0, 1]
    assert edges["cells"] == first["edges"] and len(edges["cells"]) == 8


def test_plugin_loads_in_the_gui_at_start(case, tmp_path):
    """``PYTHONPATH=flow/paraview/startup PV_PLUGIN_PATH=flow/paraview paraview``: the GUI has
    the reader, and it opens the case; Run (as its button does: InvokeCommand, then a render)
    gives the GUI's time keeper the new run's times (HOME is a temporary directory: ParaView's
    settings)."""
    require_pvpython()
    paraview, xvfb_run = shutil.which("paraview"), shutil.which("xvfb-run")
    if paraview is None or xvfb_run is None:
        if os.environ.get("CI") == "true":
            pytest.fail("paraview and xvfb-run are required on CI")
        pytest.skip("paraview GUI or xvfb-run not installed")
    report = tmp_path / "gui.json"
    fresh = new_case(tmp_path / "fresh")
    probe_script = tmp_path / "probe.py"
    probe_script.write_text(
        "import json\n"
        "from paraview import servermanager as sm\n"
        "from paraview.simple import *\n"
        "defined = sm.ProxyManager().SMProxyManager.GetProxyDefinitionManager().HasDefinition("
        "'sources', 'FlowCaseReader')\n"
        f"reader = OpenDataFile({str(case / 'case.yaml')!r})\n"
        "reader.UpdatePipelineInformation()\n"
        "times = len(reader.TimestepValues)\n"
        f"fresh = FlowCaseReader(FileName={str(fresh / 'case.yaml')!r})\n"
        f"fresh.FlowExecutable = {str(FLOW_EXECUTABLE)!r}\n"
        "fresh.RunArguments = '--set time.end=0.004'\n"
        "view = GetActiveViewOrCreate('RenderView')\n"
        "Show(fresh, view)\n"
        "Delete(reader)\n"
        "before = len(GetTimeKeeper().TimestepValues)\n"
        "fresh.InvokeCommand('Run')\n"
        "Render(view)\n"
        "json.dump({'defined': bool(defined), 'reader': reader.GetXMLName(), 'times': times,"
        " 'before_run': before, 'after_run': len(GetTimeKeeper().TimestepValues)},"
        f" open({str(report)!r}, 'w'))\n",
        encoding="utf-8")
    env = {**clean_environment(xvfb=True), "HOME": str(tmp_path), "PYTHONPATH": str(STARTUP),
           "PV_PLUGIN_PATH": str(PLUGIN_DIR)}
    proc = run_with_display(lambda: subprocess.run(
        [xvfb_run, "-a", paraview, f"--script={probe_script}", "--exit"], env=env, cwd=tmp_path,
        capture_output=True, text=True, timeout=180, check=False, stdin=subprocess.DEVNULL))
    assert proc.returncode == 0, proc.stderr
    built = json.loads(report.read_text())
    assert built == {"defined": True, "reader": "FlowCaseReader",
                     "times": len(flow.read_series(case).times), "before_run": 0,
                     "after_run": len(flow.read_series(fresh).times)}
    assert built["after_run"] > 1
