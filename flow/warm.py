"""``flow warm``: compile the time loops of the built-in laws (or of given cases) ahead of time.

A kernel depends on the structure of the law and of the shape function only (their numbers
are run-time parameters, :mod:`flow.codegen`), so a handful of kernels serves every case
of the built-in laws. ``flow warm`` compiles them into the kernel cache, one process per
core, so that a first ``flow run`` loads instead of compiling; and it compiles the generic
loops (one for each combination of the loop's parts, :data:`GENERIC_PARTS`), so that the
first run of a law of a new structure compiles only the law's functions (~1 s) and starts
in the generic loop while its own loop compiles in the background. Given case (or study)
directories, it compiles exactly the kernels those cases run.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

#: The built-in laws with no user expression, and the shape functions, warmed by default.
BUILTIN_LAWS = ("curvature", "power", "affine", "position:nakamura-ellipse",
                "position:nakamura-radial", "geodesic", "sharp-image", "area-preserving",
                "length-preserving")
BUILTIN_SHAPES = ("uniform", "smoothed", "abs", "power", "sqrt")
#: The parts of each generic loop warmed by default: ``(open_curves, topology,
#: step_control, constrained)``, every combination that a run can use (a nonlocal
#: constraint applies to closed curves only).
GENERIC_PARTS = tuple((o, t, s, c) for o in (False, True) for t in (False, True)
                      for s in (False, True) for c in (False, True) if not (o and c))


def _builtin_law(name: str):
    from flow import laws

    image, box = np.full((4, 4), 0.5), (-1.0, 1.0, -1.0, 1.0)
    if name.startswith("position:"):
        return laws.position(force=name.split(":", 1)[1])
    if name == "geodesic":
        return laws.geodesic(image, box)
    if name == "sharp-image":
        return laws.sharp_image(image, box)
    if name == "power":  # one kernel for every gamma (laws.power)
        return laws.power(gamma=2.0)
    return laws.LAWS[name]()


def _compile(law, tangential, case=None, loop: str = "inlined") -> None:
    """Run the loop once (one step and an evaluation): numba compiles and caches it.

    Without a case, on a small circle (the loop of closed curves); with one, on the case's
    own curves and settings, so that the loop has exactly the parts its runs use (open
    curves, topological changes, time.tolerance, a constraint; flow.codegen.law_source).
    ``loop``: the law's own loop or the generic one (:func:`flow.codegen.load_kernel`).
    """
    from flow import exact
    from flow.solver import TimeControl
    from flow.state import State
    from flow.stepper import Stepper

    if case is None:
        stepper = Stepper(State.from_curves([exact.circle(16, 0.5)]), law, tangential,
                          TimeControl(step=1e-6, max_steps=1), loop=loop)
    else:
        stepper = Stepper(case.state, law, tangential, case.time, topology=case.topology,
                          ends=case.ends, loop=loop)
    stepper.advance(np.inf, False, 1)
    stepper.evaluate()


def _warm_generic(open_curves: bool, topology: bool, step_control: bool,
                  constrained: bool) -> str:
    """Compile the generic loop with these parts, on a small circle or an open arc."""
    from types import SimpleNamespace

    from flow import exact, laws
    from flow.solver import TimeControl, TopologyControl
    from flow.state import State
    from flow.tangential import curvature_adjusted

    started = time.perf_counter()
    x = exact.circle(16, 0.5)
    case = SimpleNamespace(  # what _compile reads of a case
        state=(State.from_curves([x[:9]], closed=[False]) if open_curves
               else State.from_curves([x])),
        time=TimeControl(step=1e-6, max_steps=1, tolerance=1e-6 if step_control else 0.0),
        topology=TopologyControl(merge=topology), ends=None)
    _compile(laws.LAWS["area-preserving" if constrained else "curvature"](),
             curvature_adjusted("smoothed"), case, loop="generic")
    parts = [name for name, on in (("open curves", open_curves), ("topology", topology),
                                   ("tolerance", step_control), ("constraint", constrained))
             if on]
    return (f"generic loop ({', '.join(parts) or 'closed curves'}): "
            f"{time.perf_counter() - started:.1f} s")


def _kernel_source(case) -> str:
    """The law module a case's loop is generated from (the same text, the same kernel)."""
    from flow.codegen import law_source

    shape = case.tangential.shape
    return law_source(case.law.w, case.law.F, shape.phi, shape.dphi,
                      open_curves=not bool(np.all(case.state.closed)),
                      topology=bool(case.topology.enabled),
                      step_control=case.time.tolerance > 0.0,
                      constrained=case.law.constraint != "none")[0]


def _warm_builtin(law_name: str, shape: str) -> str:
    from flow.tangential import curvature_adjusted

    started = time.perf_counter()
    _compile(_builtin_law(law_name), curvature_adjusted(shape))
    return f"{law_name} + {shape}: {time.perf_counter() - started:.1f} s"


def _build(path: str, overrides: dict):
    """The case at ``path`` (a case directory, or a study's base case with ``overrides``)."""
    from flow.case import apply_overrides, build_case, load_case

    if not overrides:
        return load_case(path)
    from flow.study import load_study

    study = load_study(path)
    where = str(study.case_file)
    return build_case(apply_overrides(study.document, overrides, where=where), study.case_file,
                      where)


def _warm_case(path: str, overrides: dict) -> str:
    started = time.perf_counter()
    case = _build(path, overrides)
    _compile(case.law, case.tangential, case)
    label = path + (f" ({', '.join(f'{k}={v}' for k, v in overrides.items())})"
                    if overrides else "")
    return f"{label}: {time.perf_counter() - started:.1f} s"


def _case_jobs(paths: Sequence[str]) -> list[tuple[str, dict]]:
    """One ``(path, overrides)`` per distinct kernel of the given cases and studies.

    Every run of a study is built (not run) to find the law and shape structures it uses.
    """
    from flow.study import load_study

    jobs, seen = [], set()
    for given in paths:
        if (Path(given) / "study.yaml").is_file():
            candidates = [(given, dict(run.overrides)) for run in load_study(given).runs]
        else:
            candidates = [(given, {})]
        for path, overrides in candidates:
            text = _kernel_source(_build(path, overrides))
            if text not in seen:
                seen.add(text)
                jobs.append((path, overrides))
    return jobs


def warm(cases: Sequence[str] = (), workers: int | None = None) -> int:
    """``flow warm [CASE_DIR ...]``: compile kernels into the cache; prints one line each.

    Parameters
    ----------
    cases : sequence of str
        Case or study directories (default: the built-in laws with each shape function).
    workers : int, optional
        Processes compiling at once (default: one per core).

    Returns
    -------
    int
        0 every kernel compiled, 2 a case could not be built or a kernel failed.
    """
    from flow.errors import FlowError

    try:
        if cases:
            jobs = [(_warm_case, job) for job in _case_jobs(cases)]
        else:
            jobs = [(_warm_generic, parts) for parts in GENERIC_PARTS]
            jobs += [(_warm_builtin, (law, shape)) for law in BUILTIN_LAWS
                     for shape in BUILTIN_SHAPES]
    except FlowError as error:
        print(f"flow warm: {error}", file=sys.stderr)
        return 2
    started = time.perf_counter()
    failed = 0
    with ProcessPoolExecutor(max_workers=max(1, workers or os.cpu_count() or 1)) as pool:
        futures = [pool.submit(function, *arguments) for function, arguments in jobs]
        for future in as_completed(futures):
            try:
                print(future.result(), flush=True)
            except FlowError as error:
                failed += 1
                print(f"flow warm: {error}", file=sys.stderr, flush=True)
    print(f"{len(jobs) - failed} kernels ready in {time.perf_counter() - started:.1f} s")
    return 2 if failed else 0
