"""Output that only flow may delete, one run per output, resume that cannot mix runs (issue 11).

Findings 4 (deleting what is not flow's), 5 (two runs on one output), 6 (resume that mixes
runs), 7 (resume to an earlier end) and the disk-full and cache cases of 13.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from flow.errors import CaseError
from flow.runner import run_case

FLOW = Path(sys.executable).parent / "flow"
CASE = """\
curve: {type: circle, radius: 1, points: 24}
time: {end: 0.02, step: 1.0e-4}
output: {every: 0.005}
"""
IMAGE_CASE = """\
curve: {type: circle, radius: 1.4, points: 24}
velocity: {law: sharp-image, image: image.png, domain: [-1.5, 1.5, -1.5, 1.5]}
time: {end: 0.004, step: 1.0e-4}
output: {every: 0.001}
"""


def make(directory: Path, text: str = CASE) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    (directory / "case.yaml").write_text(text)
    return directory


def flow(*args, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(FLOW), *map(str, args)], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, check=False)


@pytest.mark.parametrize("record", ["{}", '{"status": "finished"}', "not json", None])
def test_force_refuses_a_directory_without_flows_marker(tmp_path, record):
    case = make(tmp_path / "c")
    project = tmp_path / "proj"
    project.mkdir()
    if record is not None:
        (project / "run.json").write_text(record)
    (project / "important.txt").write_text("x")
    done = flow("run", case, "--output", project, "--force", cwd=tmp_path)
    assert done.returncode == 2
    assert "refusing to delete anything in it" in done.stderr
    assert (project / "important.txt").read_text() == "x"


@pytest.mark.parametrize("resume", [False, True])
def test_force_leaves_files_flow_did_not_write(tmp_path, resume):
    case = make(tmp_path / "c")
    out = tmp_path / "out"
    assert flow("run", case, "--output", out, "--quiet", cwd=tmp_path).returncode == 0
    (out / "notes.txt").write_text("mine")
    (out / "run.json").write_text(json.dumps({**json.loads((out / "run.json").read_text()),
                                              "status": "running"}))
    (out / "curve.pvd").unlink()  # a run that died before its index: resume starts again
    args = ["--resume"] if resume else ["--force"]
    done = flow("run", case, "--output", out, *args, cwd=tmp_path)
    assert done.returncode == 2, done.stdout
    assert "holds files flow did not write (notes.txt)" in done.stderr
    assert (out / "notes.txt").read_text() == "mine"


def test_force_replaces_a_flow_output(tmp_path):
    case = make(tmp_path / "c")
    out = tmp_path / "out"
    assert flow("run", case, "--output", out, "--quiet", cwd=tmp_path).returncode == 0
    done = flow("run", case, "--output", out, "--force", "--quiet", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert json.loads((out / "run.json").read_text())["status"] == "finished"


def test_force_deletes_the_replaced_run_and_leaves_no_trace(tmp_path):
    # The replaced files are moved aside and deleted by a thread while the new run computes.
    case = make(tmp_path / "c")
    out = tmp_path / "out"
    assert flow("run", case, "--output", out, "--quiet", cwd=tmp_path).returncode == 0
    before = sorted(p.name for p in out.iterdir())
    shorter = flow("run", case, "--output", out, "--force", "--quiet", "--set", "time.end=0.005",
                   cwd=tmp_path)
    assert shorter.returncode == 0, shorter.stderr
    after = sorted(p.name for p in out.iterdir())
    assert "curve_000004.vtp" in before and "curve_000004.vtp" not in after
    assert not [name for name in after if name.startswith(".flow-replaced")]
    assert set(after) < set(before) | {".flow.lock"}


def test_force_deletes_what_a_killed_replacement_left_but_no_lookalike(tmp_path):
    case = make(tmp_path / "c")
    out = tmp_path / "out"
    assert flow("run", case, "--output", out, "--quiet", cwd=tmp_path).returncode == 0
    left = out / ".flow-replaced-0123abcd"  # a kill came before the thread deleted it
    left.mkdir()
    for name in ("curve_000000.vtp", "curve.pvd", "run.json", "history.csv"):
        shutil.copy(out / name, left / name)
    done = flow("run", case, "--output", out, "--force", "--quiet", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert not left.exists()
    lookalike = out / ".flow-replaced-4567cdef"
    lookalike.mkdir()
    (lookalike / "thesis.tex").write_text("mine")
    done = flow("run", case, "--output", out, "--force", "--quiet", cwd=tmp_path)
    assert done.returncode == 2
    assert "holds files flow did not write (.flow-replaced-4567cdef)" in done.stderr
    assert (lookalike / "thesis.tex").read_text() == "mine"
    assert (out / "curve.pvd").exists()  # nothing was deleted


def test_a_second_run_on_the_same_output_fails_at_once_and_touches_nothing(tmp_path):
    case = make(tmp_path / "c", "curve: {type: circle, radius: 10, points: 200}\n"
                "time: {end: 5, step: 1.0e-6}\noutput: {every: 0.005}\n")
    out = tmp_path / "out"
    first = subprocess.Popen([str(FLOW), "run", case, "--output", out, "--quiet"],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not (out / "curve.pvd").exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        listing = sorted(p.name for p in out.iterdir())
        for args in (["--force"], [], ["--resume"]):
            done = flow("run", case, "--output", out, *args, cwd=tmp_path)
            assert done.returncode == 2, (args, done.stderr)
            assert "is in use by another flow run (pid" in done.stderr
        now = sorted(p.name for p in out.iterdir())
        assert set(listing) <= set(now)  # nothing deleted: the first run only added files
    finally:
        first.terminate()
        first.communicate(timeout=60)
    assert json.loads((out / "run.json").read_text())["status"] == "stopped"


def _interrupted_image_run(tmp_path: Path) -> tuple[Path, Path]:
    import imageio.v3 as iio

    case = make(tmp_path / "c", IMAGE_CASE)
    image = np.zeros((32, 32), dtype=np.uint8)
    image[8:24, 8:24] = 255
    iio.imwrite(case / "image.png", image)
    out = tmp_path / "out"
    result = run_case(case, {"time.end": 0.002}, output=out)
    assert result.status == "finished"
    return case, out


def test_resume_refuses_a_changed_input_file(tmp_path):
    import imageio.v3 as iio

    case, out = _interrupted_image_run(tmp_path)
    iio.imwrite(case / "image.png", np.full((32, 32), 255, dtype=np.uint8))
    with pytest.raises(CaseError, match=r"velocity.image: differs from the file of the run "
                                        r"being resumed"):
        run_case(case, {"time.end": 0.004}, output=out, resume=True)


@pytest.mark.parametrize("damage", ["missing", "corrupt", "not flow's"])
def test_resume_refuses_a_missing_or_damaged_run_record(tmp_path, damage):
    case, out = _interrupted_image_run(tmp_path)
    if damage == "missing":
        (out / "run.json").unlink()
    elif damage == "corrupt":
        (out / "run.json").write_text('{"status": "runn')
    else:
        (out / "run.json").write_text('{"status": "stopped", "case": {}}')
    with pytest.raises(CaseError, match=r"cannot be resumed: "):
        run_case(case, {"time.end": 0.004}, output=out, resume=True)


@pytest.mark.parametrize("override", [{"time.end": 0.001}, {"time.max_steps": 5}])
def test_resume_to_an_end_already_passed_is_refused_and_nothing_changes(tmp_path, override):
    case = make(tmp_path / "c")
    out = tmp_path / "out"
    run_case(case, {"time.end": 0.01}, output=out)
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    with pytest.raises(CaseError, match=r"(is before the last snapshot|is below the steps "
                                        r"already taken)"):
        run_case(case, override, output=out, resume=True)
    after = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    assert after == before


def test_an_unusable_kernel_cache_fails_before_the_earlier_output_is_deleted(tmp_path):
    case = make(tmp_path / "c", CASE.replace("points: 24", "points: 25"))
    out = tmp_path / "out"
    assert flow("run", case, "--output", out, "--quiet", cwd=tmp_path).returncode == 0
    before = sorted(p.name for p in out.iterdir())
    cache = tmp_path / "cache"
    cache.mkdir()
    os.chmod(cache, 0o777)  # writable by others: refused
    env = {**os.environ, "FLOW_CACHE_DIR": str(cache)}
    done = subprocess.run([str(FLOW), "run", str(case), "--output", str(out), "--force"],
                          capture_output=True, text=True, timeout=300, env=env, check=False)
    assert done.returncode == 2
    assert "kernel cache" in done.stderr
    assert sorted(p.name for p in out.iterdir()) == before


def test_a_full_disk_stops_the_run_resumably(tmp_path, monkeypatch):
    """An OSError while writing (ENOSPC) is not the run's fault: status stopped, resumable."""
    import errno

    from flow.io import series

    case = make(tmp_path / "c")
    out = tmp_path / "out"
    calls = [0]
    original = series.write_vtp

    def failing(*args, **kwargs):
        calls[0] += 1
        if calls[0] == 3:
            raise OSError(errno.ENOSPC, "No space left on device")
        return original(*args, **kwargs)

    monkeypatch.setattr(series, "write_vtp", failing)
    with pytest.raises(OSError, match="No space left on device"):
        run_case(case, output=out, write=True)
    record = json.loads((out / "run.json").read_text())
    assert record["status"] == "stopped" and record["reason"] == "write-error"
    assert "flow run --resume" in record["message"]
    monkeypatch.setattr(series, "write_vtp", original)
    resumed = run_case(case, output=out, resume=True)
    assert resumed.status == "finished"
    reference = run_case(case, output=tmp_path / "ref")
    assert resumed.steps == reference.steps
    shutil.rmtree(tmp_path / "ref")
