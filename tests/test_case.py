"""Case files: every way a case can be wrong gets one CaseError naming file, key, value and rule.

``BAD`` is the catalogue of bad input (issue 7); ``tests/test_cli.py`` runs the same catalogue
through ``flow run`` and checks the one line on stderr. The hypothesis tests feed the loader
random documents and random expressions: only :class:`CaseError` comes out, and no code runs.
"""

from __future__ import annotations

import copy
import math
import re
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from flow.case import (
    MAX_POINTS,
    SCHEMA,
    apply_overrides,
    build_case,
    load_case,
    parse_override,
    resolve_case,
)
from flow.errors import CaseError

DATA = Path(__file__).parent / "data"

# A small valid case; the catalogue below breaks it one way at a time.
GOOD = "curve: {type: circle, points: 16}\ntime: {end: 0.01}\n"
TIME = "time: {end: 0.01}\n"
PWNED = "PWNED"


def law(text: str) -> str:
    return f"velocity: {{{text}}}\n{TIME}"


def curve(text: str) -> str:
    return f"curve: {{{text}}}\n{TIME}"


# (id, case.yaml text (None: no case.yaml), the message after '<file>: ' (a regex)).
BAD = [
    # YAML itself
    ("syntax-flow", "curve: [1, 2\n",
     r"YAML syntax error at line 2, column 1: expected ',' or ']'"),
    ("syntax-indent", "curve:\n  type: circle\n points: 3\n",
     r"YAML syntax error at line 3, column 2: expected <block end>"),
    ("syntax-tab", "curve:\n\ttype: circle\n",
     r"YAML syntax error at line 2, column 1: found character '\\t'"),
    ("python-tag", "curve: !!python/object/apply:os.system ['touch PWNED']\n",
     r"YAML syntax error at line 1, column 8: could not determine a constructor"),
    ("duplicate-key", "time: {end: 1}\ntime: {end: 2}\n",
     r"duplicate key 'time' at line 2 \(first at line 1\): give each key once"),
    ("not-utf8", b"name: \xff\xfe\ntime: {end: 1}\n", r"cannot be read: 'utf-8' codec"),
    ("too-deep", "curve: {center: " + "[" * 40 + "]" * 40 + "}\n" + TIME,
     r"values are nested more than 16 levels deep"),
    ("very-deep", "curve: " + "[" * 3000 + "]" * 3000 + "\n",
     r"values are nested more than 16 levels deep$"),
    ("self-reference", "curve: &a {center: *a}\n" + TIME,
     r"a YAML alias refers to a collection that contains it"),
    ("huge-integer", "time: {end: " + "9" * 5000 + "}\n",
     r"a number has too many digits \(5000 characters at line 1; at most 1000\)$"),
    # the document's shape
    ("missing-case-file", None, r"file not found: a case directory must hold case.yaml"),
    ("empty-file", "", r"the file is empty: it must be a mapping with sections curve, velocity"),
    ("only-comments", "# nothing here\n", r"the file is empty"),
    ("top-list", "- curve\n- time\n", r"must be a mapping with sections .*, not list"),
    ("top-scalar", "42\n", r"must be a mapping with sections .*, not int"),
    ("top-string", "circle\n", r"must be a mapping with sections .*, not str"),
    ("section-list", "curve: [circle, 16]\n" + TIME,
     r"curve = \['circle', 16\]: must be a mapping of keys"),
    ("section-scalar", "time: 0.5\n", r"time = 0.5: must be a mapping of keys"),
    ("unknown-top", "tangental: {kind: none}\n" + TIME,
     r"unknown key 'tangental' \(did you mean 'tangential'\?\)"),
    ("unknown-in-section", curve("type: circle, radus: 2"),
     r"unknown key 'curve.radus' \(did you mean 'radius'\?\)"),
    ("unknown-no-hint", "time: {end: 1, zzz: 1}\n", r"unknown key 'time.zzz' \(known: step, "),
    ("non-string-key", "1: 2\n" + TIME, r"unknown key '1' \(known: curve, velocity"),
    ("non-string-key-in-section", "time: {end: 1, 3.5: 1}\n", r"unknown key 'time.3.5'"),
    ("not-applicable", curve("type: circle, a: 2"),
     r"curve.a = 2: does not apply to curve.type = 'circle' \(applies to: ellipse\)"),
    ("missing-required", curve("type: parametric, x1: 'cos(2*pi*u)'"),
     r"curve.x2: is required for curve.type: parametric"),
    ("missing-end", "curve: {type: circle}\n", r"time.end: is required \(or a stopping rule"),
    # wrong types
    ("string-for-number", law("law: power, gamma: abc"), r"velocity.gamma = 'abc': must be a number"),
    ("bool-for-number", "time: {end: true}\n", r"time.end = True: must be a number"),
    ("bool-for-int", curve("points: true"), r"curve.points = True: must be an integer"),
    # YAML 1.2: yes/no/on/off are strings, not booleans
    ("yes-for-int", curve("points: yes"), r"curve.points = 'yes': must be an integer"),
    ("yes-for-bool", law("law: geodesic, image: square.png, invert: yes"),
     r"velocity.invert = 'yes': must be true or false"),
    ("off-for-bool", law("law: geodesic, image: square.png, invert: off"),
     r"velocity.invert = 'off': must be true or false"),
    # YAML 1.2: no base-60 numbers (YAML 1.1 reads 1:30 as 90)
    ("base-60-int", curve("points: 1:30"), r"curve.points = '1:30': must be an integer"),
    ("base-60-float", "time: {end: '1:30.5'}\n", r"time.end = '1:30.5': must be a number"),
    ("base-60-plain-float", "time: {end: 1:30.5}\n", r"time.end = '1:30.5': must be a number"),
    ("string-for-int", curve("points: '16'"), r"curve.points = '16': must be an integer"),
    ("float-for-int", curve("points: 16.5"), r"curve.points = 16.5: must be an integer"),
    ("date-for-number", "time: {end: 2001-01-01}\n",
     r"time.end = '2001-01-01': must be a number"),
    ("tagged-date-for-number", "time: {end: !!timestamp 2001-01-01}\n",
     r"time.end = datetime.date\(2001, 1, 1\): must be a number"),
    ("merge-key", "time: {<<: {end: 1}}\n", r"unknown key 'time.<<'"),
    ("list-for-number", "time: {end: [1]}\n", r"time.end = \[1\]: must be a number"),
    ("number-for-choice", curve("type: 3"), r"curve.type = 3: must be one of circle, ellipse"),
    ("choice-typo", curve("type: elipse"), r"curve.type = 'elipse': must be one of .*"
     r"\(did you mean 'ellipse'\?\)"),
    ("number-for-bool", law("law: geodesic, image: square.png, invert: 1"),
     r"velocity.invert = 1: must be true or false"),
    ("bad-pair", curve("type: circle, center: [0]"), r"curve.center = \[0\]: must be a list of 2"),
    ("bad-box", law("law: geodesic, image: square.png, domain: [1, 0, 0, 1]"),
     r"velocity.domain = \[1, 0, 0, 1\]: must be \[x1min, x1max, x2min, x2max\] with min < max"),
    ("bad-fields", "output: {fields: [curvatur]}\n" + TIME,
     r"output.fields = 'curvatur': must be one of curvature, .*\(did you mean 'curvature'\?\)"),
    ("text-for-name", "name: [1]\n" + TIME, r"name = \[1\]: must be text"),
    ("number-for-path", "output: {directory: 3}\n" + TIME,
     r"output.directory = 3: must be a file path"),
    ("long-value-abbreviated", "curve: {type: {" + ", ".join(f"k{i}: {i}" for i in range(200))
     + "}}\n" + TIME, r"curve.type = \{'k0': 0, 'k1': 1, .*, \.\.\.\}: must be one of"),
    # NaN, inf and out of range
    ("nan", "time: {end: .nan}\n", r"time.end = nan: must be a finite number"),
    ("inf", "time: {end: .inf}\n", r"time.end = inf: must be a finite number"),
    ("minus-inf", "time: {end: -.inf}\n", r"time.end = -inf: must be a finite number"),
    ("nan-string", "time: {end: 'nan'}\n", r"time.end = 'nan': must be a finite number"),
    ("nan-in-pair", curve("type: circle, center: [0, .nan]"),
     r"curve.center\[1\] = nan: must be a finite number"),
    ("nan-step", "time: {end: 1, step: .nan}\n", r"time.step = nan: must be a finite number"),
    ("inf-step-string", "time: {end: 1, step: 'inf'}\n",
     r"time.step = 'inf': must be a finite number"),
    ("huge-float-end", "time: {end: " + "9" * 400 + "}\n",
     r"time.end = <an integer of about 401 digits>: must be a finite number"),
    ("points-2", curve("points: 2"), r"curve.points = 2: must be >= 3"),
    ("points-negative", curve("points: -5"), r"curve.points = -5: must be >= 3"),
    ("points-huge", curve("points: 1000000000000"),
     rf"curve.points = 1000000000000: must be <= {MAX_POINTS}"),
    ("points-exponent", curve("points: 1.0e+300"),
     r"curve.points = 1e\+300: must be an integer \(written without an exponent\)"),
    ("max-steps-huge", "time: {end: 1, max_steps: " + "9" * 40 + "}\n",
     r"time.max_steps = <an integer of about 41 digits>: must be <= 1000000000$"),
    ("step-zero", "time: {end: 1, step: 0}\n", r"time.step = 0: must be > 0"),
    ("step-negative", "time: {end: 1, step: -0.001}\n", r"time.step = -0.001: must be > 0"),
    ("step-formula-negative", "time: {end: 1, step: '-N'}\n",
     r"time.step = '-N': gives -100.0: must be > 0"),
    ("step-formula-nan", "time: {end: 1, step: 'log(-N)'}\n",
     r"time.step = 'log\(-N\)': gives nan: must be > 0"),
    ("step-formula-inf", "time: {end: 1, step: '1/(N-100)'}\n",
     r"time.step = '1/\(N-100\)': gives inf: must be > 0"),
    ("end-negative", "time: {end: -1}\n", r"time.end = -1: must be >= 0"),
    ("epsilon-above-1", "tangential: {epsilon: 2}\n" + TIME,
     r"tangential.epsilon = 2.0: must be in \[0, 1\] for shape smoothed"),
    ("epsilon-negative", "tangential: {epsilon: -0.1}\n" + TIME,
     r"tangential.epsilon = -0.1: must be >= 0"),
    ("kappa-negative", "tangential: {kappa1: -1}\n" + TIME,
     r"tangential.kappa1 = -1: must be >= 0"),
    ("lambda-zero", "time: {end: 1, step: adaptive, lambda: 0}\n",
     r"time.lambda = 0: must be > 0"),
    ("every-zero", "output: {every: 0}\n" + TIME, r"output.every = 0: must be > 0"),
    ("every-negative", "output: {every: -0.1}\n" + TIME, r"output.every = -0.1: must be > 0"),
    ("every-steps-zero", "output: {every_steps: 0}\n" + TIME,
     r"output.every_steps = 0: must be >= 1"),
    ("every-and-every-steps", "output: {every: 0.1, every_steps: 3}\n" + TIME,
     r"output.every_steps = 3: give output.every or output.every_steps, not both"),
    ("radius-zero", curve("type: circle, radius: 0"), r"curve.radius = 0: must be >= 1e-06"),
    ("gamma-negative", law("law: power, gamma: -1"), r"velocity.gamma = -1: must be > 0"),
    ("collapse-ratio-negative", "time: {end: 1, collapse_ratio: -1}\n",
     r"time.collapse_ratio = -1: must be > 0"),
    # expressions
    ("expr-syntax", law("law: anisotropic, w: '1 +'"),
     r"velocity.w = '1 \+': syntax error at line 1"),
    ("expr-unknown-name", law("law: anisotropic, w: 'foo*k'"),
     r"velocity.w = 'foo\*k': unknown name 'foo' \(allowed: x1, x2, nu, k, t, L, A, pi, e, abs"),
    ("expr-import", law("law: anisotropic, w: \"__import__('os').system('touch PWNED')\""),
     r"velocity.w = \"__import__\('os'\).system\('touch PWNED'\)\": unknown name "
     r"'__import__' \(allowed: x1, x2, nu, k, t, L, A, pi, e, abs"),
    ("expr-bare-import", "tangential: {shape: expression, phi: \"__import__('os')\"}\n" + TIME,
     r"tangential.phi = \"__import__\('os'\)\": unknown name '__import__'"),
    ("expr-attribute", law("law: anisotropic, w: 'k.real'"),
     r"velocity.w = 'k.real': attribute access '.real' is not allowed"),
    ("expr-lambda", law("law: anisotropic, w: '(lambda: 1)()'"),
     r"velocity.w = '\(lambda: 1\)\(\)': only named functions can be called"),
    ("expr-comprehension", law("law: anisotropic, w: '[k for k in (1, 2)]'"),
     r"velocity.w = '\[k for k in \(1, 2\)\]': comprehensions are not allowed"),
    ("expr-huge-power", law("law: anisotropic, w: '9**9**9'"),
     r"velocity.w = '9\*\*9\*\*9': constant '9\*\*9\*\*9' overflows"),
    ("expr-huge-power-of-variable", law("law: anisotropic, w: 'k**9**9**9'"),
     r"velocity.w = 'k\*\*9\*\*9\*\*9': constant '9\*\*9\*\*9' overflows"),
    ("expr-string", law("law: anisotropic, w: \"'k'\""), r"velocity.w = \"'k'\": strings are not allowed"),
    ("expr-list", law("law: anisotropic, w: [1, 2]"),
     r"velocity.w = \[1, 2\]: must be an expression in x1, x2, nu, k"),
    ("expr-nan", law("law: anisotropic, w: .nan"), r"velocity.w = nan: unknown name 'nan'"),
    ("expr-constant-not-finite", "tangential: {shape: expression, phi: '1/0'}\n" + TIME,
     r"tangential.phi = '1/0': constant '1/0' is not finite \(division by zero\)"),
    ("expr-wrong-variable", law("law: forced, w: '1', F: 'k'"),
     r"velocity.F = 'k': unknown name 'k'"),
    ("x1-syntax", curve("type: parametric, x1: 'cos(2*pi*u', x2: 'sin(2*pi*u)'"),
     r"curve.x1 = 'cos\(2\*pi\*u': syntax error at line 1, column 4: '\(' was never closed"),
    # initial curves
    ("figure-eight", curve("type: parametric, x1: 'sin(2*pi*u)', x2: 'sin(4*pi*u)'"),
     r"curve: the initial curve is not usable: it self-intersects: edges 0 and 50 cross \(edge i joins vertices i-1 and i\)"),
    ("lopsided-figure-eight",
     curve("type: parametric, x1: 'sin(2*pi*u)*(1 + 0.5*u)', x2: 'sin(4*pi*u)'"),
     r"curve: the initial curve is not usable: it self-intersects: edges \d+ and \d+ cross"),
    ("constant-curve", curve("type: parametric, x1: '1', x2: '2'"),
     r"curve: the initial curve is not usable: it has 1 distinct points: a closed curve needs"),
    ("two-point-curve", curve("type: parametric, x1: 'sign(sin(2*pi*u))', x2: '0'"),
     r"curve: the initial curve is not usable: it has 2 distinct points: a closed curve needs at least 3"),
    ("non-finite-curve", curve("type: parametric, x1: 'log(u - 2)', x2: 'sin(2*pi*u)'"),
     r"curve: the initial curve is not usable: vertex 0 is not finite"),
    ("file-missing", curve("type: file, file: nope.csv"),
     r"curve.file = 'nope.csv': file not found \(paths are relative to the case directory\)"),
    ("file-coincident", curve("type: file, file: coincident.csv"),
     r"curve.file = 'coincident.csv': the initial curve is not usable: vertices 1 and 2 "
     r"coincide at \[1.0, 0.0\]"),
    ("file-coincident-resampled", curve("type: file, file: coincident.csv, points: 40"),
     r"curve.file = 'coincident.csv': the initial curve is not usable: vertices 1 and 2"),
    ("file-two-distinct", curve("type: file, file: two_points.csv"),
     r"curve.file = 'two_points.csv': holds 2 distinct points: a closed curve needs at least 3"),
    ("file-self-intersecting", curve("type: file, file: figure_eight.csv"),
     r"curve.file = 'figure_eight.csv': the initial curve is not usable: it self-intersects"),
    ("file-not-numbers", curve("type: file, file: not_numbers.csv"),
     r"curve.file = 'not_numbers.csv': line 3 \('1,zero'\) must hold two numbers x1, x2"),
    ("file-empty", curve("type: file, file: empty.png"), r"curve.file = 'empty.png': is an empty"),
    ("file-not-a-mesh", curve("type: file, file: not_an_image.png"),
     r"curve.file = 'not_an_image.png': cannot be read as a mesh"),
    ("file-directory", curve("type: file, file: sub"), r"curve.file = 'sub': is not a file"),
    # images
    ("image-missing", law("law: geodesic, image: nope.png"),
     r"velocity.image = 'nope.png': file not found"),
    ("image-not-an-image", law("law: geodesic, image: not_an_image.png"),
     r"velocity.image = 'not_an_image.png': is not a readable image \(PNG, JPEG, TIFF"),
    ("image-empty-file", law("law: sharp-image, image: empty.png"),
     r"velocity.image = 'empty.png': is an empty file"),
    ("image-one-pixel", law("law: geodesic, image: one_pixel.png"),
     r"velocity.image = 'one_pixel.png': must be a 2D image of at least 2x2 pixels, got shape "
     r"\(1, 1\)"),
    ("image-directory", law("law: geodesic, image: sub"), r"velocity.image = 'sub': is not a file"),
    # where to write
    ("output-up", "output: {directory: ../elsewhere}\n" + TIME,
     r"output.directory = '../elsewhere': must stay inside the case directory"),
    ("output-absolute", "output: {directory: /tmp/x}\n" + TIME,
     r"output.directory = '/tmp/x': must stay inside the case directory"),
    ("output-sneaky", "output: {directory: output/../../x}\n" + TIME,
     r"output.directory = 'output/../../x': must stay inside the case directory"),
    ("output-case-directory", "output: {directory: .}\n" + TIME,
     r"output.directory = '.': must be a subdirectory of the case directory"),
    # several curves: disjoint, or refused naming the two that cross and where
    ("curves-overlap", "curves:\n  - {type: circle, points: 32}\n"
     "  - {type: circle, points: 32, center: [1, 0]}\n" + TIME,
     r"curves\[0\]: crosses curves\[1\] at \(0\.5, 0\.861173\): initial curves must be "
     r"disjoint$"),
    ("curves-third-crosses-second", "curves:\n  - {type: circle, radius: 0.5, points: 32}\n"
     "  - {type: circle, points: 32, center: [4, 0]}\n"
     "  - {type: ellipse, a: 2, b: 0.2, points: 64, center: [5, 0]}\n" + TIME,
     r"curves\[1\]: crosses curves\[2\] at \([\d.]+, -?[\d.]+\): initial curves must be "
     r"disjoint$"),
]

DATA_FILES = ("coincident.csv", "two_points.csv", "figure_eight.csv", "not_numbers.csv",
              "empty.png", "not_an_image.png", "one_pixel.png", "square.png", "square.csv")


def make_case(directory: Path, text: str | bytes | None) -> Path:
    """A case directory holding ``text`` as case.yaml and the small input files of tests/data."""
    directory.mkdir(parents=True, exist_ok=True)
    for name in DATA_FILES:
        shutil.copy(DATA / name, directory / name)
    (directory / "sub").mkdir(exist_ok=True)
    if isinstance(text, bytes):
        (directory / "case.yaml").write_bytes(text)
    elif text is not None:
        (directory / "case.yaml").write_text(text)
    return directory


@pytest.mark.parametrize(("text", "message"), [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_case_raises_one_line_case_error(tmp_path, monkeypatch, text, message):
    case = make_case(tmp_path / "c", text)
    monkeypatch.chdir(tmp_path)
    with pytest.raises(CaseError, match=r"^c/case\.yaml: " + message) as info:
        load_case(case)
    assert "\n" not in str(info.value)
    assert len(str(info.value)) < 400
    assert not (case / "output").exists()
    assert not (tmp_path / PWNED).exists() and not (case / PWNED).exists()


def test_catalogue_ids_are_unique():
    ids = [b[0] for b in BAD]
    assert len(ids) == len(set(ids))


@pytest.mark.parametrize(("text", "check"), [
    (GOOD, lambda c: c.x0.shape == (16, 2)),
    ("curves:\n  - {type: circle, points: 32}\n  - {type: circle, radius: 0.5, points: 16}\n"
     + TIME, lambda c: c.state.curves == 2),  # nested, not crossing
    ("curve: {type: file, file: square.csv}\n" + TIME, lambda c: c.x0.shape == (4, 2)),
    ("curve: {type: file, file: square.csv, points: 40}\n" + TIME,
     lambda c: c.x0.shape == (40, 2)),
    (law("law: geodesic, image: square.png"), lambda c: c.law.name == "geodesic"),
    ("time: {end: 1, step: '0.1 * N**-2'}\n", lambda c: math.isclose(c.time.step, 1e-5)),
    ("output: {directory: results/run1}\n" + TIME,
     lambda c: c.output_dir.parts[-2:] == ("results", "run1")),
], ids=["circle", "nested-curves", "file", "file-resampled", "image", "step-formula",
        "output-subdirectory"])
def test_good_cases_load(tmp_path, text, check):
    case = load_case(make_case(tmp_path / "c", text))
    assert check(case)
    assert np.all(np.isfinite(case.x0))


def test_resolved_case_has_every_default(tmp_path):
    case = load_case(make_case(tmp_path / "c", GOOD))
    assert set(case.resolved) >= set(SCHEMA)
    assert case.resolved["time"]["step"] == "0.1 * N**-2"
    assert case.resolved["tangential"]["kind"] == "curvature-adjusted"
    assert case.resolved["curve"]["points"] == 16
    assert "a" not in case.resolved["curve"]  # only keys that apply to a circle
    # the resolved case loads again to the same case
    again = make_case(tmp_path / "again", yaml.safe_dump(case.resolved))
    assert load_case(again).resolved == case.resolved


@pytest.mark.parametrize(("overrides", "key", "value"), [
    (["time.end=0.5"], ("time", "end"), 0.5),
    (["curve.points=64"], ("curve", "points"), 64),
    ({"curve.points": 20}, ("curve", "points"), 20),
    (["tangential.kind=none"], ("tangential", "kind"), "none"),
    (["velocity.law=power", "velocity.gamma=0.5"], ("velocity", "gamma"), 0.5),
])
def test_overrides(tmp_path, overrides, key, value):
    case = load_case(make_case(tmp_path / "c", GOOD), overrides)
    assert case.resolved[key[0]][key[1]] == value


@pytest.mark.parametrize(("overrides", "message"), [
    (["time.end"], r"^--set: 'time.end' must be KEY=VALUE, e.g. time.end=0.5$"),
    (["=3"], r"^--set: '=3' must be KEY=VALUE"),
    (["curve.points.x=3"], r"^--set: curve.points = 16: is not a section$"),
    (["time.end=-1"], r"^--set: time.end = -1: must be >= 0$"),
    (["curve.pionts=3"], r"unknown key 'curve.pionts' \(did you mean 'points'\?\)$"),
    (["time.end=[1"], r"^--set: time.end = '\[1': must be a number$"),
    (["curve.center=[0, .nan]"], r"^--set: curve.center\[1\] = nan: must be a finite number$"),
])
def test_bad_overrides(tmp_path, overrides, message):
    with pytest.raises(CaseError, match=message):
        load_case(make_case(tmp_path / "c", GOOD), overrides)


def test_parse_override_reads_yaml_values():
    assert parse_override("time.step=adaptive") == ("time.step", "adaptive")
    assert parse_override("curve.center=[1, 2]") == ("curve.center", [1, 2])
    assert parse_override(" time.end = 0.5 ") == ("time.end", 0.5)


def test_apply_overrides_leaves_the_document_alone():
    document = {"time": {"end": 1}}
    assert apply_overrides(document, ["time.end=2"]) == {"time": {"end": 2}}
    assert document == {"time": {"end": 1}}


# --------------------------------------------------------------------------- properties

WHERE = "case.yaml"
KEYS = sorted({*SCHEMA, "name", "description", *(k for s in SCHEMA.values() for k in s)})


def _not_a_big_count(value) -> bool:
    # Values that would be accepted as N in (2000, MAX_POINTS] make a valid but slow case
    # (the self-intersection check is O(N^2)); everything else is fair game.
    return not (isinstance(value, int | float) and not isinstance(value, bool)
                and 2000 < value <= MAX_POINTS)


scalars = st.one_of(
    st.none(), st.booleans(),
    st.integers(-(10**6), 10**6) | st.integers() | st.sampled_from([10**400, -(10**30)]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=30),
    st.sampled_from(["adaptive", "circle", "ellipse", "parametric", "file", "none", "power",
                     "expression", "geodesic", "square.png", "square.csv", "../x", "/tmp/x",
                     "k", "1/0", "nan", "inf", "-.inf", "0.1 * N**-2", "__import__('os')"]),
).filter(_not_a_big_count)
keys = st.one_of(st.sampled_from(KEYS), st.text(max_size=12), st.integers(), st.none(),
                 st.booleans(), st.floats(allow_nan=False))
documents = st.recursive(
    scalars,
    lambda children: st.lists(children, max_size=4)
    | st.dictionaries(keys, children, max_size=5),
    max_leaves=25,
)

BASES = [
    {"curve": {"type": "circle", "points": 12}, "time": {"end": 0.01}},
    {"curve": {"type": "ellipse", "points": 20, "a": 2.0, "b": 1.0,
               "placement": "shape-function"},
     "velocity": {"law": "power", "gamma": 0.5},
     "tangential": {"kind": "curvature-adjusted", "shape": "power", "p": 0.5},
     "time": {"end": 0.1, "step": "adaptive", "lambda": 0.5},
     "output": {"every": 0.01, "fields": ["curvature", "normal"]}},
    {"curve": {"type": "parametric", "x1": "cos(2*pi*u)", "x2": "0.5*sin(2*pi*u)", "points": 24},
     "velocity": {"law": "forced", "w": "1 - 0.5*cos(4*nu)", "F": "0.1*x1"},
     "tangential": {"kind": "none"}, "time": {"end": 1, "stop_area_ratio": "10 * tau"}},
    {"curve": {"type": "file", "file": "square.csv", "points": 16},
     "velocity": {"law": "geodesic", "image": "square.png", "domain": [-1, 2, -1, 2]},
     "time": {"end": 0.5, "step": 0.001}, "output": {"directory": "out", "every_steps": 10}},
]


@pytest.fixture(scope="module")
def case_directory(tmp_path_factory):
    return make_case(tmp_path_factory.mktemp("property"), None)


def _build(document, directory: Path) -> None:
    try:
        build_case(document, directory / "case.yaml", WHERE)
    except CaseError as err:
        message = str(err)
        assert message.startswith(WHERE + ": ")
        assert "\n" not in message
        assert len(message) < 600


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                    HealthCheck.function_scoped_fixture])
@given(document=documents)
def test_random_documents_raise_only_case_errors(case_directory, document):
    _build(document, case_directory)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                    HealthCheck.function_scoped_fixture])
@given(data=st.data(), base=st.sampled_from(range(len(BASES))))
def test_mutated_valid_documents_raise_only_case_errors(case_directory, data, base):
    document = copy.deepcopy(BASES[base])
    section = data.draw(st.sampled_from(sorted(document)), label="section")
    junk = data.draw(documents, label="junk")
    how = data.draw(st.sampled_from(["replace-value", "replace-section", "add-key"]), label="how")
    if how == "replace-value":
        key = data.draw(st.sampled_from(sorted(document[section])), label="key")
        document[section][key] = junk
    elif how == "replace-section":
        document[section] = junk
    else:
        document[section][data.draw(keys, label="new key")] = junk
    _build(document, case_directory)


def test_valid_bases_build(case_directory):
    for document in BASES:
        build_case(copy.deepcopy(document), case_directory / "case.yaml", WHERE)


# Names an expression may use: the variables of its key, constants, whitelisted functions.
FUNCTIONS = {"abs", "sqrt", "exp", "log", "log10", "sin", "cos", "tan", "asin", "acos", "atan",
             "atan2", "sinh", "cosh", "tanh", "min", "max", "sign", "hypot", "cbrt"}
EXPRESSION_KEYS = {("velocity", "w"): {"x1", "x2", "nu", "k"},
                   ("tangential", "phi"): {"k"}, ("curve", "x1"): {"u"}}


class _Audit:
    """Records dangerous audit events (code execution, processes, file creation) when armed."""

    def __init__(self) -> None:
        self.armed = False
        self.events: list[tuple[str, tuple]] = []
        sys.addaudithook(self)

    def __call__(self, event: str, args: tuple) -> None:
        if not self.armed:
            return
        if event in ("exec", "os.system", "subprocess.Popen", "os.exec", "os.posix_spawn",
                     "os.fork", "ctypes.dlopen", "import"):
            self.events.append((event, args))
        elif event == "open" and len(args) > 1 and isinstance(args[1], str) and (
                set(args[1]) & set("wax+")):
            self.events.append((event, args))


AUDIT = _Audit()

expression_text = st.one_of(
    st.text(max_size=40),
    st.text(alphabet="ku0123456789.+-*/() ,_ae", max_size=40),
    st.lists(st.sampled_from(["k", "u", "nu", "x1", "__import__", "os", "(", ")", "'", ".",
                              "system", "touch PWNED", "lambda", ":", "[", "]", "for", "in",
                              "**", "9", "*", "+", "sin", "eval", "open", "getattr", "__class__",
                              ",", "exec", "globals", "()", "{", "}", "=", "if", "else"]),
             max_size=12).map("".join),
    st.sampled_from(["__import__('os').system('touch PWNED')", "open('PWNED', 'w')",
                     "().__class__.__bases__[0].__subclasses__()", "eval('1')", "exec('1')",
                     "(lambda: 1)()", "[k for k in (1, 2)]", "9**9**9", "k**9**9**9",
                     "getattr(k, 'real')", "k if k else 1", "k.real", "{'a': 1}", "f'{k}'",
                     "1e999", "sin(k, k)", "max(k)", "k @ k", "k; k", "k = 1", "yield k"]),
)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                    HealthCheck.function_scoped_fixture])
@given(text=expression_text, where=st.sampled_from(sorted(EXPRESSION_KEYS)))
def test_random_expressions_never_run_code(case_directory, monkeypatch, text, where):
    section, key = where
    document = copy.deepcopy(BASES[0])
    if where == ("velocity", "w"):
        document["velocity"] = {"law": "anisotropic", "w": text}
    elif where == ("tangential", "phi"):
        document["tangential"] = {"shape": "expression", "phi": text}
    else:
        document["curve"] = {"type": "parametric", "x1": text, "x2": "sin(2*pi*u)",
                             "points": 12}
    monkeypatch.chdir(case_directory)
    AUDIT.events.clear()
    AUDIT.armed = True
    try:
        resolved = resolve_case(document, WHERE, case_directory)
    except CaseError as err:
        assert "\n" not in str(err)
        resolved = None
    finally:
        AUDIT.armed = False
    assert AUDIT.events == []
    assert not (case_directory / PWNED).exists()
    if resolved is not None:
        from flow.expr import parse_expression

        names = parse_expression(resolved[section][key], sorted(EXPRESSION_KEYS[where])).names()
        assert names <= EXPRESSION_KEYS[where] | FUNCTIONS | {"pi", "e"}


def test_audit_hook_sees_code_execution():
    """The audit hook of the expression test would notice eval/exec or an opened file."""
    AUDIT.events.clear()
    AUDIT.armed = True
    try:
        eval("1")  # noqa: S307 - checks the hook itself
    finally:
        AUDIT.armed = False
    assert [e for e, _ in AUDIT.events] == ["exec"]



@pytest.mark.parametrize("phi, shown", [("-1", "phi(-1e+03) = -1"), ("k", "phi(-1e+03) = -1e+03"),
                                        ("1/k", "phi(")])
def test_a_shape_function_must_be_positive(tmp_path, phi, shown):
    from flow.case import build_case

    document = {"curve": {"type": "circle", "points": 16}, "velocity": {"law": "curvature"},
                "tangential": {"shape": "expression", "phi": phi}, "time": {"end": 0.01}}
    with pytest.raises(CaseError, match=r"tangential.phi = .*must be a finite positive shape "
                                        r"function of k \(Definition 1\), but " + re.escape(shown)):
        build_case(document, tmp_path / "case.yaml", "c/case.yaml")
