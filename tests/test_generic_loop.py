"""The generic loop (the law through C function pointers) and the law's own loop (inlined).

A law of a new structure first runs in the generic loop, compiled once for every law, while
a process in the background compiles its own loop; the stepper then takes that over
(:mod:`flow.codegen`). Both must compute the same numbers, to the last bit, so that the
switch is invisible in the results.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from flow import codegen, codes, laws
from flow.case import load_case
from flow.solver import evolve

#: Cases and overrides that between them use every part of the law module and of the loop:
#: w(nu), F(nu), the image channels and box, moving and sliding ends of open curves,
#: position forces with the step chosen by accuracy, a merge of two curves.
CASES = [
    ("fig7a-anisotropic3-left", ["time.end=0.02"]),
    ("fig8a-forced-left", ["time.end=0.02"]),
    ("fig10-geodesic-image", ["time.end=0.2"]),
    ("grim-reaper", ["time.end=0.05"]),
    ("quarter-circle-walls", ["time.end=0.02"]),
    ("fig9a-nakamura-ellipse", ["time.end=0.05", "time.tolerance=1e-6"]),
    ("topology-two-disks-merge", []),
]


@pytest.fixture(scope="module")
def generic_cache(tmp_path_factory):
    """A kernel cache of this module's own for the generic loops: in the shared one, their
    markers would start the generic loop, and compiles in the background, in other tests."""
    return tmp_path_factory.mktemp("generic-cache")


def _run(case, loop: str, monkeypatch, law=None, cache=None):
    with monkeypatch.context() as patch:
        patch.setenv(codegen.LOOP_ENV, loop)
        if cache is not None:
            patch.setenv("FLOW_CACHE_DIR", str(cache))
        return evolve(case.state, law or case.law, case.tangential, case.time,
                      cadence=case.cadence, topology=case.topology, ends=case.ends)


def _assert_same(a, b) -> None:
    assert (a.status, a.reason, a.steps) == (b.status, b.reason, b.steps)
    assert len(a.events) == len(b.events)
    assert a.final.t == b.final.t and a.final.dt == b.final.dt
    assert np.array_equal(a.final.x, b.final.x)
    assert a.final.fields.keys() == b.final.fields.keys()
    for name, values in a.final.fields.items():
        assert np.array_equal(values, b.final.fields[name], equal_nan=True), name


@pytest.mark.parametrize(("name", "overrides"), CASES, ids=[c[0] for c in CASES])
def test_the_generic_loop_computes_the_same_numbers(name, overrides, monkeypatch,
                                                     generic_cache) -> None:
    case = load_case(f"cases/{name}", overrides)
    generic = _run(case, "generic", monkeypatch, cache=generic_cache)
    own = _run(case, "inlined", monkeypatch)
    assert generic.steps > 10
    _assert_same(generic, own)


def test_a_constrained_law_is_the_same_in_the_generic_loop(monkeypatch, generic_cache) -> None:
    case = load_case("cases/fig4a-curvature-left", ["time.end=0.01"])
    law = laws.LAWS["area-preserving"]()
    _assert_same(_run(case, "generic", monkeypatch, law, generic_cache),
                 _run(case, "inlined", monkeypatch, law))


def test_a_new_law_starts_in_the_generic_loop_and_takes_its_own_when_compiled(
        tmp_path, monkeypatch) -> None:
    """With the generic loop compiled, a law of a new structure compiles only its C functions;
    a process in the background compiles its own loop, which the stepper takes over between
    two calls of the loop; the run ends on the same state as a run in its own loop only."""
    from flow.stepper import Stepper

    monkeypatch.setenv("FLOW_CACHE_DIR", str(tmp_path / "cache"))
    case = load_case("cases/fig7a-anisotropic3-left")
    warm = Stepper(case.state, case.law, case.tangential, case.time, loop="generic")
    warm.advance(np.inf, False, 1)
    warm.evaluate()
    assert codegen.is_compiled(warm.kernel.directory, warm.kernel.name)

    law = laws.anisotropic("1 + 0.25*cos(3*nu)*sin(nu)**2")
    stepper = Stepper(case.state, law, case.tangential, case.time, loop="auto")
    first = stepper.kernel
    assert first.name == warm.kernel.name and first.pending is not None
    assert len(first.pointers) == len(codegen.POINTER_NAMES)
    # This process compiled none of the law's own loop: the process in the background does.
    assert sys.modules[f"{first.pending}.scheme"].advance.signatures == []
    deadline = time.monotonic() + 300
    while stepper.kernel.pending is not None:
        assert time.monotonic() < deadline, (first.directory / first.pending
                                             / "compile.log").read_text()
        assert stepper.advance(np.inf, False, 20) == codes.MAX_STEPS  # mid-run
        time.sleep(0.05)
    switched_at = stepper.step
    status = stepper.advance(np.inf, False, 10**6)
    assert stepper.kernel.name == first.pending and stepper.law_data.fns == ()
    # Taken over at the start of the call that then ran its 20 steps in its own loop.
    assert stepper.loops == [(0, "generic", first.name), (switched_at - 20, "own",
                                                          first.pending)]
    assert not codegen.is_compiling(first.directory, first.pending)

    own = Stepper(case.state, law, case.tangential, case.time, loop="auto")
    assert own.kernel.name == first.pending and own.kernel.pending is None
    assert own.loops == [(0, "own", first.pending)]
    assert own.advance(np.inf, False, 10**6) == status
    assert own.step == stepper.step > switched_at > 0
    assert np.array_equal(own.x, stepper.x)
    for name, values in own.fields().items():
        assert np.array_equal(values, stepper.fields()[name], equal_nan=True), name


def test_the_run_record_says_which_loop_ran(tmp_path, monkeypatch, generic_cache) -> None:
    import json

    from flow.runner import run_case

    out = tmp_path / "o"
    for loop, kind in (("generic", "generic"), ("inlined", "own")):
        monkeypatch.setenv(codegen.LOOP_ENV, loop)
        if loop == "generic":
            monkeypatch.setenv("FLOW_CACHE_DIR", str(generic_cache))
        else:
            monkeypatch.delenv("FLOW_CACHE_DIR", raising=False)
        run_case("cases/fig8a-forced-left", ["time.end=0.01"], output=out, force=True)
        record = json.loads((out / "run.json").read_text())
        assert [(r["from_step"], r["loop"]) for r in record["loops"]] == [(0, kind)]
        assert record["loops"][0]["kernel"].startswith("flow_kernel_")


def test_flow_run_steps_in_the_generic_loop_loaded_from_the_cache(tmp_path, monkeypatch,
                                                                  generic_cache) -> None:
    """The command loads cached kernels without numba's compiler registries
    (flow._startup.fast_start); the generic loop, its law's C functions and all, loaded so,
    still runs: the second run compiles nothing, the first may."""
    import json

    from flowhelper import run_flow

    from flow.io import read_series

    monkeypatch.setenv("FLOW_CACHE_DIR", str(generic_cache))
    monkeypatch.setenv(codegen.LOOP_ENV, "generic")
    for out in (tmp_path / "first", tmp_path / "second"):
        done = run_flow("run", "cases/fig8a-forced-left", "--set", "time.end=0.01", "--quiet",
                        "--output", str(out))
        assert done.returncode == 0, done.stderr
        record = json.loads((out / "run.json").read_text())
        assert [(r["from_step"], r["loop"]) for r in record["loops"]] == [(0, "generic")]
    monkeypatch.setenv(codegen.LOOP_ENV, "inlined")
    monkeypatch.delenv("FLOW_CACHE_DIR")
    done = run_flow("run", "cases/fig8a-forced-left", "--set", "time.end=0.01", "--quiet",
                    "--output", str(tmp_path / "own"))
    assert done.returncode == 0, done.stderr
    generic, own = read_series(tmp_path / "second"), read_series(tmp_path / "own")
    assert len(generic) == len(own) > 2
    assert np.array_equal(generic.points(-1), own.points(-1))


def test_flow_warm_compiles_a_generic_loop_that_a_new_law_then_starts_in(tmp_path,
                                                                        monkeypatch) -> None:
    from flow import warm
    from flow.tangential import shape_function

    monkeypatch.setenv("FLOW_CACHE_DIR", str(tmp_path / "cache"))
    assert (True, False, True, False) in warm.GENERIC_PARTS and len(warm.GENERIC_PARTS) == 12
    line = warm._warm_generic(True, False, True, False)
    assert line.startswith("generic loop (open curves, tolerance): ")
    law, shape = laws.anisotropic("1 + 0.3*sin(2*nu)"), shape_function("smoothed", epsilon=0.2)
    kernel = codegen.load_kernel(law.w, law.F, shape.phi, shape.dphi, open_curves=True,
                                 topology=False, step_control=True, constrained=False)
    assert kernel.ready and kernel.pending is not None and kernel.pointers
    assert "OPEN_CURVES = True" in (kernel.directory / kernel.name / "law.py").read_text()
    assert "STEP_CONTROL = True" in (kernel.directory / kernel.name / "law.py").read_text()
    # Other parts: no generic loop compiled for them, so the law's own loop (compiled now).
    other = codegen.load_kernel(law.w, law.F, shape.phi, shape.dphi, open_curves=False)
    assert other.pending is None and not other.pointers


def test_one_process_at_a_time_compiles_a_loop(tmp_path) -> None:
    """The lock is held by the compiling process while it lives, and dies with it (kill -9)."""
    import signal

    package = tmp_path / "flow_kernel_x"
    package.mkdir()
    kernel = codegen.Kernel(None, np.zeros(0), (), "flow_kernel_generic",
                            pending=package.name, directory=tmp_path)
    assert not codegen.is_compiling(tmp_path, package.name)
    holder = subprocess.Popen([sys.executable, "-c", textwrap.dedent(f"""\
        import fcntl, os, sys, time
        fd = os.open({str(package / codegen.COMPILING)!r}, os.O_CREAT | os.O_RDWR)
        fcntl.flock(fd, fcntl.LOCK_EX)
        print("locked", flush=True)
        time.sleep(600)
        """)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline() == "locked\n"
        assert codegen.is_compiling(tmp_path, package.name)
        assert not codegen.compile_in_background(kernel, {"advance": ()})
        assert [p.name for p in package.iterdir()] == [codegen.COMPILING]  # nothing started
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
        holder.stdout.close()
    assert not codegen.is_compiling(tmp_path, package.name)


def test_a_compile_process_that_cannot_start_leaves_no_lock(tmp_path, monkeypatch) -> None:
    package = tmp_path / "flow_kernel_x"
    package.mkdir()
    kernel = codegen.Kernel(None, np.zeros(0), (), "flow_kernel_generic",
                            pending=package.name, directory=tmp_path)
    monkeypatch.setattr(sys, "executable", str(tmp_path / "no-python-here"))
    assert not codegen.compile_in_background(kernel, {"advance": ()})
    assert sorted(p.name for p in package.iterdir()) == ["compile.log", codegen.COMPILING]
    assert not codegen.is_compiling(tmp_path, package.name)  # no signatures, the lock free
    assert kernel.pending not in codegen._CHILDREN


def test_the_loop_is_chosen_in_the_environment(monkeypatch) -> None:
    from flow.tangential import shape_function

    monkeypatch.setenv(codegen.LOOP_ENV, "fast")
    law, shape = laws.curvature(), shape_function("uniform")
    with pytest.raises(codegen.LoopChoiceError, match=r"^environment variable FLOW_LOOP = "
                       r"'fast': must be one of auto, inlined, generic$"):
        codegen.load_kernel(law.w, law.F, shape.phi, shape.dphi)


def test_a_wrong_loop_in_the_environment_is_one_line_from_flow_run(tmp_path, monkeypatch):
    from flowhelper import run_flow

    monkeypatch.setenv(codegen.LOOP_ENV, "fast")
    done = run_flow("run", "cases/fig4a-curvature-left", "--output", str(tmp_path / "o"))
    assert done.returncode == 2
    assert done.stderr == ("flow: error: environment variable FLOW_LOOP = 'fast': must be one "
                           "of auto, inlined, generic\n")


def test_records_of_another_loop_hold_the_same_arrays() -> None:
    """The stepper hands its state to the other loop without copying it."""
    from flow import exact
    from flow.solver import TimeControl
    from flow.state import State
    from flow.stepper import Stepper
    from flow.tangential import curvature_adjusted

    stepper = Stepper(State.from_curves([exact.circle(16, 0.5)]), laws.curvature(),
                      curvature_adjusted("uniform"), TimeControl(step=1e-6), loop="inlined")
    curves, settings, law, topology = stepper._records(stepper.kernel.module)
    assert all(a is b for a, b in zip(curves, stepper.curves, strict=True))
    assert settings == stepper.settings and law.fns == ()
    assert law.prm is stepper.law_data.prm and topology.contacts is stepper.topology.contacts
