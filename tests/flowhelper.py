"""Run the ``flow`` command line in a subprocess from the tests, as a user runs it.

The command is this interpreter's ``flow.cli.main`` (the package under test), not whatever
``flow`` is first on ``PATH``.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

#: The command line of ``flow``, to be followed by its arguments.
FLOW = [sys.executable, "-c", "from flow.cli import entry; entry()"]


def run_flow(*args: str) -> subprocess.CompletedProcess[str]:
    """``flow *args``, its output captured; the exit code is the caller's to check."""
    return subprocess.run([*FLOW, *args], capture_output=True, text=True, timeout=300,
                          check=False)


def run_new_case(directory: Path, case_yaml: str) -> Path:
    """Write ``case_yaml`` as ``directory/case.yaml`` (a new directory), ``flow run`` it
    quietly and assert that it succeeded; returns ``directory``."""
    directory.mkdir(parents=True)
    (directory / "case.yaml").write_text(case_yaml, encoding="utf-8")
    proc = run_flow("run", str(directory), "--quiet")
    assert proc.returncode == 0, proc.stderr
    return directory
