"""The fast start of the ``flow`` command (``flow/_startup.py``).

In the command's process a cached kernel is loaded without numba's registries, a compile
runs without the BLAS probe, and numba is imported without SciPy. They must leave the
results as they are.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import pyvista as pv

from flow.runner import run_case

ROOT = Path(__file__).resolve().parents[1]
CASE = ROOT / "cases" / "fig4a-curvature-left"
SHORT = ["time.end=0.01"]

RUN = """
import json, sys
from flow._startup import fast_start
fast_start()
fast_start()  # idempotent
from flow.runner import run_case
result = run_case(sys.argv[1], ["time.end=0.01"], output=sys.argv[2], force=True, quiet=True)
print(json.dumps({"status": result.status,
                  "registries": "numba.np.arraymath" in sys.modules,
                  "blas": "scipy.linalg" in sys.modules, "scipy": "scipy" in sys.modules}))
"""

COMPILE = """
import json, sys
import numpy as np
from flow._startup import fast_start
fast_start()
from numba import njit

@njit  # not cached: a compile, which loads numba's registries (np.sort needs them)
def sorted_sum(a):
    return np.sort(a)[:3].sum()

value = sorted_sum(np.array([5.0, 1.0, 4.0, 2.0, 3.0]))
print(json.dumps({"value": value, "registries": "numba.np.arraymath" in sys.modules,
                  "blas": "scipy.linalg" in sys.modules}))
"""


def _python(script: str, *args: str) -> dict:
    proc = subprocess.run([sys.executable, "-c", script, *args], capture_output=True,
                          text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _last_snapshot(directory: Path) -> pv.PolyData:
    return pv.read(sorted(directory.glob("curve_*.vtp"))[-1])


def test_a_fast_start_loads_the_cached_kernel_alone_and_runs_the_same(tmp_path):
    plain = run_case(CASE, SHORT, output=tmp_path / "plain", force=True, quiet=True)  # warms
    assert plain.status == "finished"
    fast = _python(RUN, str(CASE), str(tmp_path / "fast"))
    # fig4a needs no SciPy: numba's version check of it is skipped too.
    assert fast == {"status": "finished", "registries": False, "blas": False, "scipy": False}
    a, b = _last_snapshot(tmp_path / "plain"), _last_snapshot(tmp_path / "fast")
    assert np.array_equal(a.points, b.points)
    assert set(a.point_data.keys()) == set(b.point_data.keys())
    for name in a.point_data.keys():
        assert np.array_equal(a.point_data[name], b.point_data[name]), name


def test_a_compile_after_a_fast_start_loads_the_registries_without_the_blas_probe():
    assert _python(COMPILE) == {"value": 6.0, "registries": True, "blas": False}


FAULTS = """
import resource, sys
import numpy as np
from numpy._core.multiarray import _set_madvise_hugepage
from flow._startup import keep_freed_memory
_set_madvise_hugepage(False)  # count 4 KiB pages, not 2 MiB ones
if sys.argv[1] == "keep":
    assert keep_freed_memory()
a = np.ones(2 << 20)  # 16 MiB
b = np.ones(5 << 19)  # 20 MiB
del a, b
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
c = np.ones(30 << 17)  # 30 MiB
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_flow_run_keeps_freed_memory_for_the_next_snapshot() -> None:
    """After :func:`flow._startup.keep_freed_memory` a large array freed is memory the next
    one reuses: no page faults, where glibc by default returns it to the kernel (one fault
    per 4 KiB page of the new array, 7680 for 30 MiB)."""
    faults = {mode: int(subprocess.run([sys.executable, "-c", FAULTS, mode], check=True,
                                       capture_output=True, text=True).stdout)
              for mode in ("default", "keep")}
    assert faults["default"] > 7000
    assert faults["keep"] < 100
