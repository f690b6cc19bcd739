"""The generated law module, the kernel key and its cache, and the light import of flow."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from flow import codegen, laws
from flow.tangential import shape_function

ROOT = Path(__file__).resolve().parents[1]


def test_the_default_law_module_is_the_generated_source() -> None:
    law, shape = laws.curvature(), shape_function("uniform")
    text, slots = codegen.law_source(law.w, law.F, shape.phi, shape.dphi, codegen.DEFAULT_TITLE)
    assert slots == {}
    assert (ROOT / "flow" / "law.py").read_text() == text


@pytest.mark.parametrize(("build", "values"), [
    (lambda v: (laws.power(v, 1e-3), shape_function("smoothed", epsilon=0.1)), (0.2, 0.5, 0.9)),
    (lambda v: (laws.affine(), shape_function("smoothed", epsilon=v)), (0.0, 0.1, 0.5, 0.9, 1.0)),
    (lambda v: (laws.curvature(), shape_function("power", p=v)), (1 / 3, 2 / 3, 1.0, 2.0)),
    (lambda v: (laws.sharp_image(np.ones((2, 2)), (0, 1, 0, 1), F_max=v, F_min=-v),
                shape_function("uniform")), (1.0, 30.0)),
    (lambda v: (laws.position(force="nakamura-radial", p=v), shape_function("uniform")),
     (1.0, 1.956)),
])
def test_parameter_values_share_one_kernel(build, values) -> None:
    """The numbers of a law or shape function are read at run time: one law module text."""
    texts, parameters = set(), []
    for value in values:
        law, shape = build(value)
        text, slots = codegen.law_source(law.w, law.F, shape.phi, shape.dphi)
        texts.add(text)
        parameters.append(tuple(slots.values()))
    assert len(texts) == 1
    assert len(set(parameters)) == len(values)


def test_a_law_of_another_structure_gets_another_module() -> None:
    shape = shape_function("uniform")
    a = codegen.law_source(laws.anisotropic("1 + 0.5*cos(3*nu)").w, laws.curvature().F,
                           shape.phi, shape.dphi)[0]
    b = codegen.law_source(laws.anisotropic("1 + 0.5*sin(3*nu)").w, laws.curvature().F,
                           shape.phi, shape.dphi)[0]
    assert a != b


def test_repeated_subexpressions_are_computed_once() -> None:
    """sign() writes its argument three times; nested, the written-out text explodes, the
    generated code does not (one assignment per distinct subexpression)."""
    text = "sign(" * 8 + "x1" + ")" * 8
    law = laws.expression(F=text)
    shape = shape_function("uniform")
    source = codegen.law_source(law.w, law.F, shape.phi, shape.dphi)[0]
    body = source.split("def law_f")[1].split("def shape_phi")[0]
    assert body.count(" = ") == 8
    assert len(body) < 1000


def _copy_package(tmp_path: Path) -> Path:
    copy = tmp_path / "pkg" / "flow"
    shutil.copytree(ROOT / "flow", copy, ignore=shutil.ignore_patterns("__pycache__"))
    return copy


def test_the_key_covers_every_source_the_loop_runs(tmp_path, monkeypatch) -> None:
    copy = _copy_package(tmp_path)
    monkeypatch.setattr(codegen, "_PACKAGE_DIR", copy)
    monkeypatch.setattr(codegen, "_dependency_digest", codegen._dependency_digest.__wrapped__)
    names = {p.name for p in codegen.dependencies()}
    assert {"scheme.py", "scheme_open.py", "scheme_common.py", "kernels.py", "codes.py"} <= names
    law_text = (copy / "law.py").read_text()
    keys = {codegen.kernel_key(law_text)}
    for name in sorted(names):
        path = copy / name
        path.write_text(path.read_text() + "\n# changed\n")
        keys.add(codegen.kernel_key(law_text))
    keys.add(codegen.kernel_key(law_text + "\n"))
    assert len(keys) == len(names) + 2


CURVATURE_OF_A_CIRCLE = textwrap.dedent("""
    import numpy as np
    from flow import exact, laws, tangential
    from flow.solver import evaluate_fields
    s = evaluate_fields(exact.circle(32, 2.0), laws.curvature(), tangential.Tangential("none"))
    print(repr(float(np.mean(s.fields["curvature"]))))
""")


def test_a_changed_dependency_rebuilds_the_kernel(tmp_path) -> None:
    """Edit kernels.py in a copy of the package: a warm cache must not run the old code."""
    copy = _copy_package(tmp_path)
    env = {**os.environ, "PYTHONPATH": str(copy.parent), "FLOW_CACHE_DIR": str(tmp_path / "c"),
           "NUMBA_CACHE_DIR": str(tmp_path / "numba")}

    def run() -> float:
        out = subprocess.run([sys.executable, "-c", CURVATURE_OF_A_CIRCLE], env=env, cwd=tmp_path,
                             capture_output=True, text=True, timeout=600, check=True)
        return float(out.stdout)

    first = run()
    assert first == pytest.approx(0.5, rel=1e-2)
    kernels = copy / "kernels.py"
    source = kernels.read_text()
    line = "        k[i] = (nu_dual[i] - nu_dual[i - 1]) / r[i]\n"
    assert line in source
    kernels.write_text(source.replace(line, line.replace("/ r[i]", "/ r[i] * 3.0")))
    # Edges 1..N-1 now have three times their curvature (edge 0 has its own line): rebuilt.
    assert run() == pytest.approx(first * (1 + 3 * 31) / 32, rel=1e-9)
    assert len(list((tmp_path / "c" / "kernels").glob("flow_kernel_*"))) == 2


def test_import_flow_is_light() -> None:
    code = ("import sys, flow; heavy = [m for m in ('numba', 'vtk', 'vtkmodules', 'pyvista', "
            "'yaml', 'dask', 'scipy', 'matplotlib') if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=60)
    assert out.stdout.strip() == "[]"
    code = ("import sys; from flow import evolve; heavy = [m for m in ('vtk', 'vtkmodules', "
            "'pyvista', 'yaml', 'dask', 'matplotlib') if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=60)
    assert out.stdout.strip() == "[]"


def test_flow_warm_compiles_the_loop_a_case_runs(tmp_path) -> None:
    """`flow warm CASE` compiles the very loop the case's run loads (here one with topological
    changes and a step chosen by accuracy, parts a plain loop leaves out): the run after it
    adds no kernel package and no compiled file to the cache."""
    case = tmp_path / "case"
    case.mkdir()
    (case / "case.yaml").write_text(textwrap.dedent("""\
        curves:
          - {type: circle, radius: 1, center: [-1.25, 0], points: 40}
          - {type: circle, radius: 1, center: [1.25, 0], points: 40}
        velocity: {law: expression, w: "0", F: "-1"}
        topology: {merge: true}
        time: {step: adaptive, tolerance: 1e-6, end: 0.01}
        """))
    cache = tmp_path / "cache"
    env = {**os.environ, "FLOW_CACHE_DIR": str(cache)}
    flow = [sys.executable, "-m", "flow"]
    subprocess.run([*flow, "warm", str(case)], env=env, check=True, capture_output=True,
                   timeout=600)
    packages = sorted(p.name for p in (cache / "kernels").glob("flow_kernel_*"))
    law = (cache / "kernels" / packages[0] / "law.py").read_text()
    assert len(packages) == 1
    assert "TOPOLOGY_CHANGES = True" in law and "STEP_CONTROL = True" in law
    assert "OPEN_CURVES = False" in law and "CONSTRAINED = False" in law
    compiled = sorted(p.name for p in cache.rglob("*.nbc"))
    assert compiled
    subprocess.run([*flow, "run", str(case), "--quiet"], env=env, check=True,
                   capture_output=True, timeout=600)
    assert sorted(p.name for p in (cache / "kernels").glob("flow_kernel_*")) == packages
    assert sorted(p.name for p in cache.rglob("*.nbc")) == compiled


def _default_warm_sources() -> set[str]:
    """The law modules of the built-in laws' kernels that ``flow warm`` compiles by default."""
    from flow import warm
    from flow.tangential import curvature_adjusted

    sources = set()
    for name in warm.BUILTIN_LAWS:
        law = warm._builtin_law(name)
        for shape_name in warm.BUILTIN_SHAPES:
            shape = curvature_adjusted(shape_name).shape
            sources.add(codegen.law_source(
                law.w, law.F, shape.phi, shape.dphi, open_curves=False, topology=False,
                step_control=False, constrained=law.constraint != "none")[0])
    return sources


def test_flow_warm_compiles_the_loop_of_every_shipped_case_of_a_built_in_law() -> None:
    """Each case in ``cases/`` of a built-in law (no user expression) on closed curves runs a
    kernel among those that ``flow warm`` with no argument compiles: its first run loads."""
    from flow import warm
    from flow.case import load_case

    sources = _default_warm_sources()
    covered = []
    for directory in sorted((ROOT / "cases").glob("*/case.yaml")):
        case = load_case(directory.parent)
        if case.law.name not in warm.BUILTIN_LAWS and case.law.name != "position":
            continue
        if not np.all(case.state.closed) or case.topology.enabled or case.time.tolerance > 0:
            continue
        assert warm._kernel_source(case) in sources, directory.parent.name
        covered.append(case.law.name)
    assert {"curvature", "power", "affine", "position", "geodesic", "sharp-image"} <= set(covered)
