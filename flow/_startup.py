"""Start-up of the ``flow`` command: what only the command's own process may change.

Two costs of numba come before the first step of a run, and neither buys flow anything:

- Loading a function from numba's cache first "refreshes" the compiler's contexts: it
  imports and installs every registry of implementations numba has (array maths, random,
  typed containers, ...; 0.2-0.3 s). Those are what a *compile* needs; the cached machine
  code needs only numba's runtime (NRT). In the command's process a cache load initializes
  the runtime alone; a compile (a cache miss) still refreshes the contexts, in numba's
  compiler itself.
- Loading numba's array maths probes for BLAS by importing ``scipy.linalg`` (0.2 s).
  flow's kernels use no BLAS (no ``np.dot``, no ``np.linalg``), so when a compile loads the
  registries the probe is answered "no BLAS" at once.
- Importing numba imports SciPy (~10 ms) only to check that its version suits numba's; in
  the command's process numba is imported without it (flow imports SciPy itself where it
  uses it, e.g. for exact solutions).

A library user's process (``import flow``) is left alone: its own numba code may need both.

One cost of the C library's memory allocator comes with every snapshot of a large run: the
fields, the points and the compressed blocks of a snapshot of 1e6 points are ~0.3 GB of
arrays that are freed once it is written, and glibc gives the pages of such large blocks
back to the kernel at once; the next snapshot then faults them in afresh (about 1 GB/s on
this machine). :func:`keep_freed_memory` has ``flow run``'s process keep them for reuse.
"""

from __future__ import annotations

import importlib.abc
import sys


class _Refuse(importlib.abc.MetaPathFinder):
    """Refuses a package (and its submodules) while it is on ``sys.meta_path``."""

    def __init__(self, package: str, why: str) -> None:
        self.package, self.why = package, why

    def find_spec(self, fullname, path, target=None):  # noqa: ARG002 - importlib API
        if fullname == self.package or fullname.startswith(self.package + "."):
            raise ImportError(self.why)
        return None


def _import_numba() -> None:
    """``import numba``, without the SciPy it imports only for a version check."""
    if "numba" in sys.modules or "scipy" in sys.modules:
        return
    blocker = _Refuse("scipy", "numba's version check of SciPy is skipped")
    sys.meta_path.insert(0, blocker)
    try:
        import numba  # noqa: F401 - imported for its side effect on sys.modules
    finally:
        sys.meta_path.remove(blocker)


def fast_start() -> None:
    """Make numba's cache loads and first compile cheap in this process (module docstring).

    Idempotent. Leaves numba as it is if its internals are not the expected ones.
    """
    _import_numba()
    from numba.core import caching, cpu
    from numba.core.runtime import rtsys

    cache = caching.Cache
    if getattr(cache.load_overload, "_flow", False) or not (
        hasattr(cache, "_load_overload") and hasattr(cache, "_guard_against_spurious_io_errors")
        and hasattr(cpu.CPUContext, "load_additional_registries")
    ):
        return

    def load_overload(self, sig, target_context):
        # numba's own version first calls target_context.refresh().
        rtsys.initialize(target_context)
        with self._guard_against_spurious_io_errors():
            return self._load_overload(sig, target_context)
        return None  # the guard swallowed an I/O error: a cache miss

    registries = cpu.CPUContext.load_additional_registries

    def load_additional_registries(self):
        if "scipy.linalg" in sys.modules or "numba.np.arraymath" in sys.modules:
            return registries(self)
        blocker = _Refuse("scipy.linalg", "flow's kernels use no BLAS")
        sys.meta_path.insert(0, blocker)
        try:
            return registries(self)
        finally:
            sys.meta_path.remove(blocker)

    load_overload._flow = True
    cache.load_overload = load_overload
    cpu.CPUContext.load_additional_registries = load_additional_registries


#: glibc's ``mallopt`` parameters (malloc.h): M_TRIM_THRESHOLD, M_TOP_PAD, M_MMAP_THRESHOLD.
_M_TRIM_THRESHOLD, _M_TOP_PAD, _M_MMAP_THRESHOLD = -1, -2, -3
#: Blocks up to this size come from the heap, whose free memory is reused (glibc's maximum
#: on 64-bit systems, 32 MiB: the arrays of a curve of up to 4e6 points).
_HEAP_BLOCKS = 32 << 20


def keep_freed_memory() -> bool:
    """Have glibc keep freed memory for the next snapshot (module docstring); True if it does.

    Large blocks come from the heap and the heap is not trimmed while the process lives
    (``mallopt``: mmap threshold 32 MiB, trim threshold 1 GiB, 64 MiB of padding at each
    growth), which is what the environment variables ``MALLOC_MMAP_THRESHOLD_`` and
    ``MALLOC_TRIM_THRESHOLD_`` set. Measured in ``flow run`` processes of a circle of 1e6
    points, 10 steps and 2 snapshots, with and without, alternated four times: 2.31-2.39 s
    against 2.52-2.67 s. The process's memory stays at its peak until it exits, which is
    the run's end. Does nothing where there is no glibc.
    """
    from flow.io.atomic import linux_libc  # flow run imports flow.io next anyway

    mallopt = linux_libc("mallopt")
    if mallopt is None:  # not Linux, or not glibc (musl has no mallopt)
        return False
    import ctypes  # loaded already by linux_libc

    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    return all(mallopt(option, value) == 1 for option, value in (
        (_M_MMAP_THRESHOLD, _HEAP_BLOCKS), (_M_TRIM_THRESHOLD, 1 << 30),
        (_M_TOP_PAD, 64 << 20)))
