"""``flow study STUDY_DIR``: parameter sweeps of a case on Dask, gathered into tables.

This module gathers the public names of four, one concern each: :mod:`flow.study_spec` (the
study file, :func:`load_study`), :mod:`flow.study_execute` (Dask, :func:`run_study`),
:mod:`flow.study_results` (the output files and resuming) and :mod:`flow.study_tables`
(``table.md``, :func:`render_tables`).

A study directory holds ``study.yaml``::

    name: Tables 2-5                  # optional title
    case: case.yaml                   # the base case (file or case directory), relative path
    set: {time.end: 1.5}              # optional: overrides applied to every run
    sweep:                            # dotted case keys -> lists; every combination is a run
      curve.points: [16, 32, 64, 128, 256]
      tangential.epsilon: [0, 0.1, 0.5, 0.9]
    variants:                         # optional: named override sets, one more sweep axis
      column: phi                     # its column in results.csv (default: variant)
      values:
        uniform: {tangential.shape: smoothed, tangential.epsilon: 0}
        k^(2/3): {tangential.shape: power, tangential.p: 0.6666666666666666}
    measures:                         # what each run computes while it runs (flow.measures)
      errors: {exact: affine-ellipse, t_M: 1.5, M: 200}    # E_p*_q*
      eoc: {over: curve.points}                            # EOC_p*_q* between N/2 and N
      discrepancy: {exact: weighted-ellipse, T: 1, M: 200} # DL_q*, DA_q*
      defects: {}                                          # DL, DA of the initial polygon
      distance: {rescale: false}      # HD, MD, EL, EA against the case's exact solution at
                                      # time.end (curve.type exact, or a circle; issue 15)
    table:                            # the tables of table.md
      - title: Table 2 (eps = 0)
        layout: eoc                   # N x p rows, E/EOC columns as in Tables 2-5
        where: {tangential.epsilon: 0}
        published: {16: [[0.538022, null, ...], ...], ...}   # the paper's rows, if visible
      - title: Table 6
        layout: grid                  # rows x columns, each a study column or 'measure'
        rows: phi
        columns: measure
        measures: [DL_q1, DL_q2, DL_qinf, DA_q1, DA_q2, DA_qinf]

Everything is checked (:func:`load_study`) before any run starts; a problem is a
:class:`~flow.errors.CaseError` naming ``study.yaml``, the key path, the value and the rule.
A combination that makes the case itself invalid (``curve.points: 2``) is not a study error:
that run fails, with the case's message, and the others go on.

Every combination runs as its own :func:`flow.runner.run_case` (``write=False``) in one Dask
task: on a :class:`distributed.LocalCluster` with one single-threaded worker process per core
(``--workers N``), or on an existing cluster (``--scheduler ADDRESS``); the same code path, a
:class:`distributed.Client` either way. The workers must see the study's files under the same
paths (they receive the case document, but images and point files are read by the worker).

Output, in ``STUDY_DIR/output/``, rewritten atomically after every completed run:

* ``results.csv`` -- tidy: one row per run and measure; one column per swept parameter (named
  by its key, and the variant column), then ``measure`` and ``value``. Only finished runs have
  rows; the ``EOC_*`` rows are derived from two runs (N/2 and N) and recomputed every time.
* ``runs.csv`` -- one row per run: the parameter columns, ``status`` (``finished`` or
  ``failed``), ``message``, ``steps``, ``wall_time`` (seconds, of the run itself).
* ``table.md`` -- the tables as laid out in the paper, the published value in parentheses
  beside each computed one where the paper's table is visible, failed runs with their message.
* ``study.json`` -- the resolved study and a fingerprint of what the results depend on.

Rerunning a study skips the runs already finished in ``runs.csv`` (``--force`` reruns all);
failed runs are retried. The fingerprint covers the base case, ``set``, ``variants`` and
``measures``: if one of them changed, the old results are refused (``--force`` discards
them), while adding sweep values just adds runs.

Exit codes: 0 every run finished, 2 bad study file or arguments (CaseError), 3 some runs
failed (the others are complete), 130 stopped (``should_stop``; the CLI exits 143 for a
SIGTERM): pending runs are cancelled, completed ones are kept and a rerun resumes. With
``--scheduler`` a run already executing on an external worker cannot be interrupted; it
finishes there and its result is discarded; the local cluster's workers are killed.

Bounds (checked by :func:`load_study` before any work): :data:`MAX_RUNS` combinations,
:data:`MAX_SAMPLES` samples per measure, a ``table[].format`` at most
:data:`MAX_FORMAT_WIDTH` wide with at most :data:`MAX_FORMAT_PRECISION` digits. ``--scheduler``
is ``tcp://HOST:PORT`` (:func:`parse_scheduler`), probed with a bounded read of its handshake
(:func:`probe_scheduler`) before distributed connects. Every wait on the network or on Dask
has a deadline and polls ``should_stop`` every :data:`POLL` seconds (:func:`_wait`).
"""

from __future__ import annotations

from flow.study_execute import (  # noqa: F401 - the names of flow.study
    CLOSE_TIMEOUT,
    CONNECT_TIMEOUT,
    EXIT_BAD,
    EXIT_FAILED,
    EXIT_OK,
    EXIT_STOPPED,
    LOST_TIMEOUT,
    MAX_ADDRESS_CHARS,
    MAX_HANDSHAKE_BYTES,
    POLL,
    STARTUP_TIMEOUT,
    STOP_CLOSE_TIMEOUT,
    build_measures,
    execute_run,
    parse_scheduler,
    probe_scheduler,
    run_study,
)
from flow.study_results import (  # noqa: F401 - the names of flow.study
    derived_eoc,
    read_previous,
    write_outputs,
)
from flow.study_spec import (  # noqa: F401 - the names of flow.study
    LAYOUTS,
    MAX_FORMAT_PRECISION,
    MAX_FORMAT_WIDTH,
    MAX_RUNS,
    MAX_SAMPLES,
    MEASURE_KEYS,
    OUTPUT,
    RUN_COLUMNS,
    STUDY_FILE,
    TABLE_KEYS,
    TOP_KEYS,
    Record,
    Run,
    Study,
    Table,
    format_cell,
    load_study,
    study_file,
)
from flow.study_tables import (  # noqa: F401 - the names of flow.study
    AGREEMENT,
    render_tables,
)
