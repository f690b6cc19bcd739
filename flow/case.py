"""Case files: YAML -> frozen, validated objects (the names of :mod:`flow.case`).

A case is one YAML document with the sections ``curve`` (or ``curves``), ``velocity``,
``tangential``, ``time``, ``topology`` and ``output`` (and optional ``name``,
``description``). :func:`load_case` reads it, checks it against the schema before anything
runs and builds the objects a run needs; a problem is a :class:`~flow.errors.CaseError`
naming the file, the key path, the value and the rule. The work is done by four modules,
one concern each, whose public names this module gathers:

* :mod:`flow.schema` -- every key, its default and rule (:data:`SCHEMA`), the one validator
  and the one error display; :func:`resolve_case` fills in every default;
* :mod:`flow.loading` -- YAML 1.2 within limits (:func:`parse_yaml`), ``--set`` overrides
  (:func:`apply_overrides`);
* :mod:`flow.inputs` -- curve files and images (:func:`read_curves`, :func:`load_image`);
* :mod:`flow.build` -- the objects: :class:`Case`, :func:`build_case`, :func:`load_case`.
"""

from __future__ import annotations

from flow.build import (  # noqa: F401 - the names of flow.case
    FIG3,
    STARTER,
    Case,
    InitialCurves,
    build_case,
    build_curve,
    build_curves,
    build_ends,
    build_law,
    build_tangential,
    build_time,
    build_topology,
    check_snapshots,
    load_case,
    starter_case,
)
from flow.inputs import (  # noqa: F401 - the names of flow.case
    COORDINATE_COLUMNS,
    CURVE_COLUMN,
    MAX_IMAGE_PIXELS,
    MAX_INPUT_BYTES,
    MAX_SMOOTHING_PIXELS,
    TABLE_SUFFIXES,
    load_image,
    read_curves,
)
from flow.loading import (  # noqa: F401 - the names of flow.case
    CASE_FILE,
    MAX_CASE_BYTES,
    MAX_KEY_PARTS,
    MAX_NUMBER_DIGITS,
    MAX_OVERRIDES,
    apply_overrides,
    case_file,
    parse_override,
    parse_yaml,
    read_document,
)
from flow.schema import (  # noqa: F401 - the names of flow.case
    CLOSED_TYPES,
    CURVE_TYPES,
    EDGE_DETECTORS,
    EDGE_FIELDS,
    END_CONDITIONS,
    ENDS,
    EXACT_CURVES,
    MAX_COORDINATE,
    MAX_CURVES,
    MAX_INT,
    MAX_NESTING,
    MAX_NODES,
    MAX_POINTS,
    MAX_SHOWN,
    MAX_SNAPSHOTS,
    MAX_STEPS,
    MIN_SIZE,
    OPEN_TYPES,
    PLACEMENTS,
    POINT_FIELDS,
    SCHEMA,
    SECTIONS,
    SHAPES,
    TANGENTIAL_KINDS,
    TOP_LEVEL,
    WALLS,
    Key,
    case_error,
    curve_sections,
    exact_solution_of,
    resolve_case,
)
