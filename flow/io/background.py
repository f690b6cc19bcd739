"""Calls run in order by one background thread: a run's files written while its loop steps.

The compiled loop releases the GIL while it steps (numba's ``nogil``), so the snapshot it
just returned can be written by another thread meanwhile: a run with many snapshots pays
about the larger of its stepping and its writing, not their sum. The output files are then
written by that thread alone, in the order the run asked for them, so every guarantee of a
synchronous writer holds (the history rows before the snapshot files, a snapshot's files
durable before the index lists them): the thread only changes *when* each call runs.

An error of a call (a full disk) is kept; the calls after it are dropped, and the error is
raised in the caller's thread by the next :meth:`OrderedWorker.submit`, :meth:`drain` or
:meth:`close`, as a synchronous writer would have raised it a little earlier.
"""

from __future__ import annotations

import sys
import threading
from collections import deque
from collections.abc import Callable
from typing import Any


class OrderedWorker:
    """Run submitted calls one after another, in submission order, in a thread of their own.

    Parameters
    ----------
    name : str
        Name of the thread (shown by debuggers and ``py-spy``).
    depth : int, default 3
        Calls submitted and not yet finished (the one running included); :meth:`submit`
        blocks beyond.
    budget : int, default 256 MiB
        Bytes that the unfinished calls may hold (each :meth:`submit` says its ``nbytes``):
        :meth:`submit` also blocks while they would exceed it, though one call is always let
        through. Snapshots of millions of points then wait one at a time, as with a writer
        in the caller's thread plus one, instead of ``depth`` of them.
    switch_interval : float, default 0.001
        While the thread lives, the interpreter's switch interval is at most this many seconds
        (``sys.setswitchinterval``; restored by :meth:`close`). At CPython's 5 ms a caller
        back from GIL-free compiled code waits for the thread's pure-Python work up to that
        long: 0.3 ms of 1 ms per snapshot of a small curve.

    Notes
    -----
    The thread is not a daemon: at interpreter exit it finishes the calls already submitted
    (the snapshots a run computed are written), then ends; it never waits for more once the
    main thread has ended.
    """

    def __init__(self, name: str, depth: int = 3, budget: int = 1 << 28,
                 switch_interval: float = 0.001) -> None:
        self._name = name
        self._depth = max(1, int(depth))
        self._budget = int(budget)
        self._switch_interval = float(switch_interval)
        self._previous_interval: float | None = None
        # One condition guards the calls waiting, the count and bytes of the unfinished ones
        # (waiting or running), and wakes whoever waits on a change of them.
        self._state = threading.Condition()
        self._calls: deque[tuple[Callable[..., Any], tuple[Any, ...], int] | None] = deque()
        self._pending = 0
        self._pending_bytes = 0
        self._error: BaseException | None = None
        self._dropped = False  # set by the first error: the calls after it are not run
        self._closed = False
        self._thread: threading.Thread | None = None  # started by the first call

    @property
    def idle(self) -> bool:
        """True when every call submitted has run."""
        return self._pending == 0

    def submit(self, fn: Callable[..., Any], *args: Any, nbytes: int = 0) -> None:
        """Queue ``fn(*args)``, which holds ``nbytes`` until it has run; raise the error of an
        earlier call, if any (then nothing is queued)."""
        self._raise()
        if self._closed:
            raise ValueError(f"{self._name}: the worker is closed")
        if self._thread is None:
            self._previous_interval = sys.getswitchinterval()
            sys.setswitchinterval(min(self._previous_interval, self._switch_interval))
            self._thread = threading.Thread(target=self._work, name=self._name, daemon=False)
            self._thread.start()
        with self._state:
            while self._pending and (self._pending >= self._depth
                                     or self._pending_bytes + nbytes > self._budget):
                self._state.wait()
            self._pending += 1
            self._pending_bytes += nbytes
            self._calls.append((fn, args, nbytes))
            self._state.notify_all()

    def drain(self) -> None:
        """Wait until every call submitted has run; raise the first error of one."""
        with self._state:
            while self._pending:
                self._state.wait()
        self._raise()

    def close(self) -> None:
        """Run the calls still queued, end the thread, and raise the first error of a call."""
        if not self._closed:
            self._closed = True
            if self._thread is not None:
                with self._state:
                    self._calls.append(None)
                    self._state.notify_all()
                self._thread.join()
                if self._previous_interval is not None:
                    sys.setswitchinterval(self._previous_interval)
        self._raise()

    def _raise(self) -> None:
        error = self._error
        if error is not None:
            self._error = None  # raised once: a caller that handles it may close cleanly
            raise error

    def _work(self) -> None:
        main = threading.main_thread()
        while True:
            with self._state:
                while not self._calls:
                    if not self._state.wait(timeout=0.25) and not main.is_alive():
                        return  # the interpreter is exiting and nothing is left
                call = self._calls.popleft()
            if call is None:
                return
            fn, args, nbytes = call
            try:
                if self._error is None and not self._dropped:
                    fn(*args)
            except BaseException as err:  # kept for the caller's thread, raised there
                self._error = err
                self._dropped = True
            finally:
                with self._state:
                    self._pending -= 1
                    self._pending_bytes -= nbytes
                    self._state.notify_all()
