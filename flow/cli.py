"""The ``flow`` command line: the only module that reads ``sys.argv`` or calls ``sys.exit``.

Exit codes: 0 finished, 2 bad input (case, study, arguments), 3 numerical
breakdown, 4 stopped at time.max_steps, 130 interrupted (SIGINT), 143 terminated
(SIGTERM), 129 hung up (SIGHUP).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import textwrap
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import NoReturn

EXIT_OK, EXIT_BAD_INPUT, EXIT_FAILED, EXIT_MAX_STEPS = 0, 2, 3, 4
EXIT_SIGNAL = {signal.SIGINT: 130, signal.SIGTERM: 143, signal.SIGHUP: 129}

EXIT_CODES = """\
exit codes:
  0    finished (end time or a stopping rule)
  2    bad input: one line on stderr naming the file (or --set), the key, the value, the rule
  3    numerical breakdown (status failed; the last good state is written)
  4    stopped at time.max_steps (resume with a larger time.max_steps)
  130  interrupted by Ctrl-C (SIGINT)
  143  terminated (SIGTERM)
  129  hung up (SIGHUP)
       (after 130, 143, 129 the current state is written; --resume continues the run to the
       same result as an uninterrupted one)"""


class _StopFlag:
    """Set by SIGINT/SIGTERM; the run polls it, writes the current snapshot and stops."""

    def __init__(self) -> None:
        self.signal: int | None = None

    def __call__(self) -> bool:
        return self.signal is not None

    def install(self) -> None:
        def handler(signum, frame):  # noqa: ARG001 - signal API
            if self.signal is not None:
                raise KeyboardInterrupt  # a second Ctrl-C: stop at once
            self.signal = signum

        for signum in EXIT_SIGNAL:
            signal.signal(signum, handler)


def _wrap(text: str) -> str:
    return textwrap.fill(text, width=88)


def _parser() -> argparse.ArgumentParser:
    formatter = argparse.RawDescriptionHelpFormatter
    parser = argparse.ArgumentParser(
        prog="flow", formatter_class=formatter,
        description=_wrap("Plane curves (one or many, closed, on surfaces) moving by curvature, "
                    "orientation and position, with the curvature adjusted tangential "
                    "redistribution of Sevcovic & Yazaki (2011). A run is a case directory "
                    "(case.yaml); its output is a VTP/PVD series for ParaView and pyvista."),
        epilog="examples:\n  flow new mycase && flow run mycase\n"
               "  flow run cases/fig4a-curvature-left --set time.end=0.1\n"
               "  flow run CMD --help  (for each command)\n\n" + EXIT_CODES)
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    parser.add_argument("-V", "--version", action="store_true",
                        help="print the version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    # --debug also after the command (flow run CASE --debug); SUPPRESS keeps the main default.
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                        help="show tracebacks on errors")

    run = sub.add_parser(
        "run", parents=[common], formatter_class=formatter,
        help="run a case directory and write its VTP/PVD series",
        description=_wrap("Validate CASE (a directory holding case.yaml, or a case file), evolve "
                    "its curves and write CASE/output/: curve.pvd with one curve_NNNNNN.vtp "
                    "per snapshot, edges.pvd, history.csv, curves.csv, events.csv, run.json "
                    "and the resolved case.yaml. Progress goes to stderr (a bar on a "
                    "terminal, a line every few seconds otherwise)."),
        epilog="examples:\n"
               "  flow run cases/fig4a-curvature-left\n"
               "  flow run cases/fig4a-curvature-left --set curve.points=200 "
               "--set time.end=0.1 --output /tmp/run --force\n"
               "  flow run cases/fig4a-curvature-left --resume   # after Ctrl-C or kill\n\n"
               + EXIT_CODES)
    run.add_argument("case", help="case directory (holding case.yaml) or case file")
    run.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                     help="override a key for this run (repeatable), e.g. --set time.end=0.5")
    run.add_argument("--output", metavar="DIR", help="output directory (default CASE/output)")
    run.add_argument("--force", action="store_true",
                     help="replace an existing output (only one flow wrote)")
    run.add_argument("--resume", action="store_true",
                     help="continue an interrupted or stopped run from its last snapshot")
    run.add_argument("--quiet", action="store_true", help="no progress on stderr")

    check = sub.add_parser(
        "check", parents=[common], formatter_class=formatter,
        help="validate a case directory without running it",
        description=_wrap("Read and validate CASE (every key, the initial curves, the images) and "
                    "print a one-line summary; write nothing."),
        epilog="examples:\n  flow check cases/fig4a-curvature-left\n"
               "  flow check mycase --set velocity.law=affine\n\n" + EXIT_CODES)
    check.add_argument("case", help="case directory (holding case.yaml) or case file")
    check.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                       help="override a key (repeatable), as for flow run")

    new = sub.add_parser(
        "new", parents=[common], formatter_class=formatter,
        help="write a commented starter case directory",
        description=_wrap("Create NAME/case.yaml, a commented starter case to edit and run."),
        epilog="example:\n  flow new mycase && flow run mycase")
    new.add_argument("name", help="directory to create")

    for name, text in (("bench", "benchmark the time loop (the Table 6 problem)"),
                       ("study", "run a parameter study on Dask"),
                       ("warm", "compile the time loops of the built-in laws (or of given "
                                "cases) into the kernel cache")):
        # Their options are parsed by _bench_parser, _study_parser, _warm_parser (flow CMD
        # --help shows them).
        sub.add_parser(name, help=text, add_help=False).add_argument(
            "args", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    return parser


class _OneLineParser(argparse.ArgumentParser):
    """argparse that raises CaseError instead of exiting (the CLI prints it in one line)."""

    def error(self, message: str):
        from flow.schema import case_error

        raise case_error(self.prog, "", ..., f"{message} (see {self.prog} --help)")


def _study_parser() -> argparse.ArgumentParser:
    parser = _OneLineParser(
        prog="flow study",
        description="Run every combination of a study directory's sweep on Dask and write "
                    "STUDY_DIR/output/results.csv, runs.csv and table.md.")
    parser.add_argument("study", help="study directory (holding study.yaml) or study file")
    parser.add_argument("--workers", type=int, default=None,
                        help="worker processes of the local cluster (default: one per core)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="use an existing Dask cluster, e.g. tcp://127.0.0.1:8786")
    parser.add_argument("--force", action="store_true",
                        help="rerun every run, discarding earlier results")
    parser.add_argument("--quiet", action="store_true", help="no progress lines")
    return parser


def study_command(argv: Sequence[str], should_stop: Callable[[], bool] | None = None) -> int:
    """``flow study STUDY_DIR [--workers N] [--scheduler ADDRESS] [--force] [--quiet]``.

    Returns :func:`flow.study.run_study`'s code; a bad option is a CaseError (one line).
    """
    args = _study_parser().parse_args(list(argv))
    from flow.study import run_study

    return run_study(args.study, workers=args.workers, scheduler=args.scheduler,
                     force=args.force, quiet=args.quiet, should_stop=should_stop)


def _sizes(text: str) -> tuple[int, ...]:
    """``--sizes 64,256``: numbers of points of ``flow bench``."""
    try:
        sizes = tuple(int(part) for part in text.split(",") if part.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"--sizes {text!r}: expected integers like "
                                         "64,256,1024") from None
    if not sizes or min(sizes) < 3:
        raise argparse.ArgumentTypeError(f"--sizes {text!r}: every N must be >= 3")
    return sizes


def _positive(text: str) -> int:
    """A count of ``flow bench`` (``--steps``, ``--repeat``, ``--curves``): an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} must be >= 1")
    return value


def _bench_parser() -> argparse.ArgumentParser:
    from flow.bench import SIZES

    parser = argparse.ArgumentParser(
        prog="flow bench",
        description="Time flow's Section 5 scheme on the Table 6 problem (tau = 0.1/N^2).")
    parser.add_argument("--sizes", type=_sizes, default=SIZES, metavar="N,N,...",
                        help="numbers of points (default: 64,256,1024,4096)")
    parser.add_argument("--steps", type=_positive, default=None,
                        help="steps per timed run (default: max(200, 2e7/N), at most 5 N^2)")
    parser.add_argument("--repeat", type=_positive, default=3,
                        help="timed runs per size, the best is reported (default: 3)")
    parser.add_argument("--json", action="store_true",
                        help="print one JSON list on stdout and nothing else")
    parser.add_argument("--curves", type=_positive, default=None, metavar="C",
                        help="time C curves of N points each against one curve of C*N points")
    parser.add_argument("--end-to-end", action="store_true",
                        help="whole flow run processes: fig4a with 353 and 2 snapshots, 1e6 "
                             "points, the ellipse to an area error of 2e-4 and 1e-6")
    parser.add_argument("--topology", action="store_true",
                        help="the cost of the topology checks per step (two merging disks, "
                             "2000 points)")
    parser.add_argument("--c", action="store_true",
                        help="also build bench/step.c with gcc -O3 -march=native, check it "
                             "ends on the same polygon and time it")
    parser.add_argument("--snapshots", action="store_true",
                        help="the cost of writing one snapshot file (N = 100, 1e4, 1e6, each "
                             "compression; --vtk adds VTK's own writer)")
    parser.add_argument("--vtk", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--contacts", action="store_true",
                        help="the contact search, reconnection and resampling primitives of "
                             "flow.topology (2000 and 1e5 points; no --json)")
    return parser


def bench_command(argv: Sequence[str]) -> int:
    """``flow bench [--sizes N,N,...] [--json] ...``: :func:`flow.bench.run_bench`."""
    args = _bench_parser().parse_args(list(argv))
    if args.snapshots:
        from flow.io.bench import DEFAULT_SIZES, VARIANTS, bench_snapshots, format_table

        rows = bench_snapshots(DEFAULT_SIZES, VARIANTS, budget=1.0, vtk=args.vtk)
        print(json.dumps(rows, indent=1) if args.json else format_table(rows))
        return EXIT_OK
    if args.contacts:
        from flow.topology import bench

        bench()  # prints its table
        return EXIT_OK
    from flow.bench import run_bench

    return run_bench(args.sizes, args.steps, args.repeat, as_json=args.json, curves=args.curves,
                     end_to_end=args.end_to_end, topology=args.topology, c=args.c)


def _warm_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="flow warm",
        description="Compile the time loops of the built-in laws (every law with each shape "
                    "function) and the generic loops (with which the first run of a law of a "
                    "new structure compiles in about 1 s), or the loops of the given case or "
                    "study directories, into the kernel cache, so that later runs load them "
                    "instead of compiling.")
    parser.add_argument("cases", nargs="*", help="case or study directories (default: the "
                        "built-in laws)")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                        help="processes compiling at once (default: one per core)")
    return parser


def warm_command(argv: Sequence[str]) -> int:
    """``flow warm [CASE_DIR ...] [--workers N]``: :func:`flow.warm.warm`."""
    args = _warm_parser().parse_args(list(argv))
    from flow._startup import fast_start
    from flow.warm import warm

    fast_start()
    return warm(args.cases, args.workers)


def _run(args, stop: _StopFlag) -> int:
    from flow._startup import fast_start, keep_freed_memory

    fast_start()
    keep_freed_memory()
    from flow.runner import run_case

    from flow.errors import CaseError

    if args.force and args.resume:
        raise CaseError("", "--force", ..., "and --resume exclude each other: --resume "
                        "continues the run in the output, --force replaces it")
    stop.install()
    result = run_case(args.case, args.set, output=args.output, force=args.force,
                      resume=args.resume, quiet=args.quiet, should_stop=stop)
    if result.reoriented:
        print("note: an initial curve ran the other way round; it was reversed (first vertex "
              "kept): outer boundaries run counter-clockwise, holes clockwise",
              file=sys.stderr)
    stream = sys.stdout if result.status == "finished" else sys.stderr
    if result.reason == "resumed-finished":
        print(f"finished: {result.message}", file=stream)
        return EXIT_OK
    written = f"{result.snapshots} snapshot{'' if result.snapshots == 1 else 's'}"
    print(f"{result.status}: {result.message} ({written} in "
          f"{result.output_dir}, {result.wall_time:.1f} s)", file=stream)
    if result.status == "failed":
        return EXIT_FAILED
    if result.status == "stopped":
        if result.reason == "max-steps":
            return EXIT_MAX_STEPS
        return EXIT_SIGNAL.get(stop.signal, 130)
    return EXIT_OK


def _check(args) -> int:
    from flow._startup import fast_start

    fast_start()
    from flow.case import load_case

    case = load_case(args.case, args.set)
    time = case.time
    step = "adaptive" if time.step is None else f"{time.step:g}"
    print(f"{case.file}: ok (N = {case.x0.shape[0]}, law {case.law.name}, tangential "
          f"{case.tangential.kind}, step {step}, end {time.end:g})")
    return EXIT_OK


def _new(args) -> int:
    from flow.case import CASE_FILE, starter_case
    from flow.errors import CaseError

    directory = Path(args.name)
    target = directory / CASE_FILE
    if target.exists():
        raise CaseError(str(target), "", ..., "already exists; choose another name")
    directory.mkdir(parents=True, exist_ok=True)
    target.write_text(starter_case())
    print(f"wrote {target}; run it with: flow run {directory}")
    return EXIT_OK


def _one_line(err: BaseException) -> str:
    """The message of ``err`` on one line (a bad case gets exactly one line on stderr)."""
    text = " ".join(part.strip() for part in str(err).splitlines() if part.strip())
    return text or type(err).__name__


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``flow`` command; returns the exit code."""
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = _parser()
    # `bench`, `study` and `warm` have parsers of their own (argparse's REMAINDER would
    # refuse a leading option such as `flow bench --json`).
    first = next((i for i, a in enumerate(argv) if not a.startswith("-")), None)
    if first is not None and argv[first] in ("bench", "study", "warm"):
        args = parser.parse_args(argv[: first + 1])
        args.args = argv[first + 1:]
    else:
        args = parser.parse_args(argv)
    if args.version:
        from flow import __version__

        print(f"flow {__version__}")
        return EXIT_OK
    if args.command is None:
        parser.print_help()
        return EXIT_BAD_INPUT
    from flow.errors import FlowError

    stop = _StopFlag()
    try:
        if args.command == "run":
            return _run(args, stop)
        if args.command == "check":
            return _check(args)
        if args.command == "new":
            return _new(args)
        if args.command == "bench":
            return bench_command(args.args)
        if args.command == "warm":
            return warm_command(args.args)
        if args.command == "study":
            from flow.study import EXIT_STOPPED

            stop.install()
            code = study_command(args.args, should_stop=stop)
            # A stopped study exits as a stopped run: 130 for SIGINT, 143 for SIGTERM.
            return EXIT_SIGNAL.get(stop.signal, code) if code == EXIT_STOPPED else code
    except (FlowError, OSError) as err:
        if args.debug:
            traceback.print_exc()
        print(f"flow: error: {_one_line(err)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("flow: interrupted", file=sys.stderr)
        return EXIT_SIGNAL.get(stop.signal, 130)
    return EXIT_BAD_INPUT


def entry() -> NoReturn:
    """The ``flow`` command and ``python -m flow``: :func:`main`, then a quick exit.

    A process that loaded numba spends ~0.1 s tearing its interpreter down after the work is
    done (freeing every object of numba's compiler and of LLVM), a sixth of a small run. So
    once :func:`main` has returned (every file written and closed), the exit does what
    CPython's own does first -- join the non-daemon threads, run the exit handlers (``atexit``,
    ``weakref.finalize``), flush the standard streams -- and then ends the process with that
    status, without the teardown. An exception out of :func:`main` exits the usual way.
    """
    try:
        code = main()
    except SystemExit as done:  # argparse's --help and usage errors
        if not (done.code is None or isinstance(done.code, int)):
            raise
        code = done.code or 0
    _exit_now(code)


def _exit_now(code: int) -> NoReturn:
    import atexit
    import threading

    shutdown = getattr(threading, "_shutdown", None)
    run_exit_handlers = getattr(atexit, "_run_exitfuncs", None)
    if shutdown is None or run_exit_handlers is None:  # another Python: the usual exit
        sys.exit(code)
    # What the interpreter's exit calls first: the threading module's exit hooks (pools of
    # concurrent.futures end their threads there), then a join of every non-daemon thread.
    shutdown()
    run_exit_handlers()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe: nothing left to tell
            pass
    os._exit(code)


if __name__ == "__main__":
    entry()
