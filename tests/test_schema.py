"""The one schema: the Python API's defaults are the case file's, and one error display.

Every default of a library signature (:mod:`flow.laws`, :mod:`flow.tangential`, the solver's
controls) that stands for a case key equals that key's default in :data:`flow.schema.SCHEMA`,
so a script and a case file without the key compute the same.
"""

from __future__ import annotations

import inspect
import math

import pytest

from flow import laws
from flow.errors import CaseError
from flow.schema import SCHEMA, Checker, case_error
from flow.solver import TimeControl, TopologyControl
from flow.tangential import Tangential, curvature_adjusted, shape_function

# The library callables, the schema section their parameters stand for, and the parameters
# named otherwise than their key (None: a parameter of another kind than the key's value,
# checked below or not a default: Tangential.shape is a ShapeFunction, TimeControl.step a
# number where the case has a formula in N).
LIBRARY = [
    (laws.power, "velocity", {}),
    (laws.affine, "velocity", {}),
    (laws.geodesic, "velocity", {}),
    (laws.sharp_image, "velocity", {}),
    (shape_function, "tangential", {"name": "shape"}),
    (curvature_adjusted, "tangential", {}),
    (Tangential, "tangential", {"shape": None}),
    (TimeControl, "time", {"lam": "lambda", "step": None}),
    (TopologyControl, "topology", {}),
]
# Keys the schema leaves unset (None: off) where the library has the value that is off.
OFF = {("time", "end"): math.inf, ("time", "stop_area_ratio"): 0.0,
       ("time", "stop_stationary"): 0.0, ("time", "tolerance"): 0.0}


def _defaults():
    for function, section, aliases in LIBRARY:
        for name, parameter in inspect.signature(function).parameters.items():
            key = aliases.get(name, name)
            if parameter.default is not inspect.Parameter.empty and key in SCHEMA[section]:
                yield pytest.param(function, name, section, key,
                                   id=f"{function.__qualname__}.{name}={section}.{key}")


DEFAULTS = list(_defaults())


def test_the_library_defaults_cover_the_disagreements_of_issue_17():
    ids = {p.id for p in DEFAULTS}
    for want in ("geodesic.smoothing=velocity.smoothing", "Tangential.kappa1=tangential.kappa1",
                 "shape_function.epsilon=tangential.epsilon", "TimeControl.lam=time.lambda"):
        assert want in ids, sorted(ids)


@pytest.mark.parametrize(("function", "name", "section", "key"), DEFAULTS)
def test_every_library_default_is_the_schema_default(function, name, section, key):
    default = inspect.signature(function).parameters[name].default
    if (section, key) in OFF:
        assert SCHEMA[section][key].default is None
        assert default == OFF[(section, key)]
        return
    want = SCHEMA[section][key].default
    assert default == want and type(default) is type(want), (default, want)


def test_a_tangential_without_shape_has_the_schema_shape():
    shape = Tangential("curvature-adjusted").shape
    assert shape.name == SCHEMA["tangential"]["shape"].default
    assert shape(0.0) == pytest.approx(shape_function("smoothed", epsilon=0.1)(0.0))


@pytest.mark.parametrize(("call", "message"), [
    (lambda c: c.mapping("set", [1]), r"^study.yaml: set = \[1\]: must be a mapping$"),
    (lambda c: c.mapping("", {"swep": 1}, ("sweep",)),
     r"^study.yaml: unknown key 'swep' \(did you mean 'sweep'\?\)$"),
    (lambda c: c.case_key("sweep", "curve.pionts"),
     r"^study.yaml: unknown key 'sweep.curve.pionts' \(did you mean 'points'\?\)$"),
    (lambda c: c.positive("measures.errors.t_M", -1.0),
     r"^study.yaml: measures.errors.t_M = -1.0: must be a finite number > 0$"),
    (lambda c: c.count("measures.errors.M", 0),
     r"^study.yaml: measures.errors.M = 0: must be an integer >= 1$"),
    (lambda c: c.check("curve", "points", 2, SCHEMA["curve"]["points"]),
     r"^study.yaml: curve.points = 2: must be >= 3$"),
])
def test_one_checker_and_one_error_display_for_cases_and_studies(call, message):
    with pytest.raises(CaseError, match=message):
        call(Checker("study.yaml"))


def test_the_error_display_is_one_line_with_a_long_value_cut():
    error = case_error("case.yaml", "curve.x1", "u" * 500, "first line\n  second line")
    text = str(error)
    assert "\n" not in text and len(text) < 200
    assert text.endswith(": first line second line")
