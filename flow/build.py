"""Building a case: the resolved schema sections -> the objects a run needs (:class:`Case`).

:func:`load_case` reads a case file (:mod:`flow.loading`), checks it against the schema
(:func:`flow.schema.resolve_case`) and builds the initial curves, the law, the tangential
velocity, the time and topology controls and the end conditions (:func:`build_case`);
the geometry, the step count ``time.end / time.step`` and the snapshot count are bounded
before the curve is built.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from flow import laws
from flow.errors import CaseError, ExpressionError, FlowError, GeometryError
from flow.expr import parse_expression
from flow.geometry import prepare_polygon
from flow.inputs import MAX_SMOOTHING_PIXELS, inside, load_image, read_curves_at, read_points
from flow.laws import NormalVelocity
from flow.loading import apply_overrides, case_file, parse_override, read_document
from flow.schema import (
    MAX_COORDINATE,
    MAX_SNAPSHOTS,
    MAX_STEPS,
    MIN_SIZE,
    case_error,
    curve_sections,
    display_path,
    exact_solution_of,
    resolve_case,
)
from flow.solver import Cadence, TimeControl, TopologyControl
from flow.state import State, orient_by_nesting
from flow.surfaces import first_undefined
from flow.tangential import Tangential, shape_function

# The test curves of Fig. 3 (Section 6), as expressions in u.
FIG3 = {
    "fig3-left": ("cos(2*pi*u)",
                  "0.7*sin(2*pi*u) + sin(cos(2*pi*u)) + (sin(6*pi*u)*sin(2*pi*u))**2"),
    "fig3-right": ("1.5*cos(2*pi*u)",
                   "1.5*(0.6*sin(2*pi*u) + 0.5*(sin(6*pi*u)*sin(2*pi*u))**2 "
                   "+ 0.4*sin(2*(1.5*cos(2*pi*u))**2) + 0.1*sin(3*exp(-1.5*cos(2*pi*u))))"),
}



@dataclass(frozen=True, eq=False)
class Case:
    """A validated case, ready to run.

    Attributes
    ----------
    file : Path
        The case file (``CASE_DIR/case.yaml``).
    resolved : dict
        The document with every default filled in (plain YAML data).
    state : State
        The initial curves: simple, disjoint, the closed ones oriented by nesting (an outer
        boundary counter-clockwise, a hole clockwise), the open ones as given.
    law, tangential, time, cadence
        What :func:`flow.solver.evolve` needs.
    fields : tuple of str
        Point arrays to write.
    output_dir : Path
    reversed_curves : tuple of bool
        Per curve: True if the input ran the other way and was reversed.
    turning : tuple of float
        Per curve: the total turning of the tangent the run keeps (+-2 pi m).
    embedded : tuple of bool
        Per curve: simple (self-intersections are refused and a breakdown).
    ends : dict
        The end conditions of the open curves, ``curve id -> (start, end)``
        (:class:`flow.ends.End`), for ``evolve(..., ends=case.ends)``.
    """

    file: Path
    resolved: dict
    state: State
    law: NormalVelocity
    tangential: Tangential
    time: TimeControl
    cadence: Cadence
    fields: tuple[str, ...]
    output_dir: Path
    reversed_curves: tuple[bool, ...] = ()
    turning: tuple[float, ...] = ()
    embedded: tuple[bool, ...] = ()
    topology: TopologyControl = TopologyControl()
    ends: Mapping[int, tuple] = field(default_factory=dict)

    @property
    def directory(self) -> Path:
        return self.file.parent

    @property
    def x0(self) -> np.ndarray:
        """The initial points of all curves, shape (M, 2) (one curve: its polygon)."""
        return self.state.x

    @property
    def reoriented(self) -> bool:
        """True if an input curve was reversed to follow the orientation rule."""
        return any(self.reversed_curves)


def _parametric(x1: str, x2: str, where: str) -> Callable[[np.ndarray], np.ndarray]:
    e1 = parse_expression(x1, ("u",), where=f"{where}: curve.x1")
    e2 = parse_expression(x2, ("u",), where=f"{where}: curve.x2")

    def curve(u: np.ndarray) -> np.ndarray:
        u = np.asarray(u, dtype=float)
        return np.stack([np.broadcast_to(e1.evaluate(u=u), u.shape),
                         np.broadcast_to(e2.evaluate(u=u), u.shape)], axis=1)

    return curve


def _resample_closed(points: np.ndarray, n: int) -> np.ndarray:
    """N points uniform in arc length along the closed polyline, the last at its first point."""
    closed = np.vstack([points, points[:1]])
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(closed, axis=0).T))])
    target = s[-1] * np.arange(1, n + 1) / n
    return np.stack([np.interp(target, s, closed[:, 0]), np.interp(target, s, closed[:, 1])],
                    axis=1)


def _resample_open(points: np.ndarray, n: int) -> np.ndarray:
    """N points uniform in arc length along the open polyline, from its first to its last point."""
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(points, axis=0).T))])
    target = s[-1] * np.arange(n) / (n - 1)
    target[-1] = s[-1]
    return np.stack([np.interp(target, s, points[:, 0]), np.interp(target, s, points[:, 1])],
                    axis=1)


def build_curve(curve: dict, where: str, directory: Path) -> np.ndarray:
    """The initial polygon of the ``curve`` section (not yet oriented or checked).

    An open curve (``closed: false``) of ``N`` points is ``z(i / (N - 1))``, ``i = 0..N-1``:
    both ends are points of the curve.
    """
    from flow import placement

    kind = curve["type"]
    n = curve["points"]
    if kind == "file":
        return read_points(directory, curve["file"], where, curve["closed"])
    if not curve["closed"]:
        u = np.arange(n) / (n - 1)
        if kind == "segment":
            a, b = np.asarray(curve["from"]), np.asarray(curve["to"])
            x = a + u[:, None] * (b - a)
            x[-1] = b
            return x
        if kind == "arc":
            cx, cy = curve["center"]
            r = curve["radius"]
            first, last = np.radians(curve["angles"])
            angle = first + u * (last - first)
            return np.stack([cx + r * np.cos(angle), cy + r * np.sin(angle)], axis=1)
        return _parametric(curve["x1"], curve["x2"], where)(u)
    if kind == "circle":
        r = curve["radius"]
        cx, cy = curve["center"]
        z = _parametric(f"{cx!r} + {r!r}*cos(2*pi*u)", f"{cy!r} + {r!r}*sin(2*pi*u)", where)
    elif kind == "ellipse":
        cx, cy = curve["center"]
        z = _parametric(f"{cx!r} + {curve['a']!r}*cos(2*pi*u)",
                        f"{cy!r} + {curve['b']!r}*sin(2*pi*u)", where)
    elif kind in FIG3:
        z = _parametric(*FIG3[kind], where)
    elif kind == "exact":
        z = exact_solution_of({"curve": curve}, where).at(curve["t0"])
    else:
        z = _parametric(curve["x1"], curve["x2"], where)
    how = curve["placement"]
    if how == "uniform":
        return z(np.arange(1, n + 1) / n)
    if how == "crystalline":
        return placement.place_crystalline(z, n)
    shape = shape_function(curve["placement_shape"], epsilon=curve["placement_epsilon"],
                           p=curve["placement_p"], phi=curve.get("placement_phi"),
                           where=f"{where}: curve.placement_phi")
    return placement.place_by_shape(z, n, shape)


def _check_smoothing(velocity: dict, shape: tuple[int, int], where: str) -> None:
    """The Gaussian of the geodesic law is at most :data:`MAX_SMOOTHING_PIXELS` pixels wide."""
    x1min, x1max, x2min, x2max = velocity["domain"]
    ny, nx = shape
    sigma = velocity["smoothing"] / min((x1max - x1min) / nx, (x2max - x2min) / ny)
    if sigma > MAX_SMOOTHING_PIXELS:
        raise case_error(where, "velocity.smoothing", velocity["smoothing"],
                         f"is {sigma:.3g} pixels of the {nx}x{ny} image on its domain: at most "
                         f"{MAX_SMOOTHING_PIXELS:g} pixels (a Gaussian kernel of "
                         f"{2 * int(4 * MAX_SMOOTHING_PIXELS + 0.5) + 1} pixels)")


#: The keys of the ``velocity`` section that an image law (one whose builder takes the
#: ``intensity``) reads itself: the image is loaded and passed as ``intensity`` and ``box``.
IMAGE_KEYS = ("image", "domain", "invert")


def build_law(velocity: dict, where: str, directory: Path) -> NormalVelocity:
    """The normal velocity law of the ``velocity`` section, built by its registry entry.

    The resolved section holds only the keys that apply to its law (:data:`SCHEMA`); those
    given (not None) are the keyword arguments of the law's builder in
    :data:`flow.laws.LAWS`, and an image law gets the image of ``velocity.image``.
    """
    law = velocity["law"]
    arguments = {key: value for key, value in velocity.items()
                 if key != "law" and key not in IMAGE_KEYS and value is not None}
    try:
        if "intensity" in inspect.signature(laws.LAWS[law]).parameters:
            image = load_image(directory / velocity["image"], where, velocity["invert"],
                               given=velocity["image"])
            if "smoothing" in arguments:
                _check_smoothing(velocity, image.shape, where)
            arguments.update(intensity=image, box=velocity["domain"])
        return laws.make_law(law, **arguments)
    except ExpressionError as err:
        raise case_error(where, "velocity", ..., str(err)) from None


def _check_surface(law: NormalVelocity, velocity: dict, x0: np.ndarray, where: str) -> None:
    """Refuse a surface (or force) that is not defined along the initial curve."""
    force = parse_expression(str(velocity.get("F") or "0"), laws.F_VARIABLES)
    bad = first_undefined(law.surface, x0, force)
    if bad is None:
        return
    what, x1, x2, value = bad
    key = "velocity.F" if what == "F" else "velocity.z"
    quantity = "F" if what == "F" else ("z" if what == "z" else f"its derivative {what}")
    raise case_error(where, key, velocity["F" if what == "F" else "z"],
                     f"is not defined on the initial curve: {quantity} = {value!r} at (x1, x2) = "
                     f"({x1:.6g}, {x2:.6g}); the surface must be defined, with finite first and "
                     f"second derivatives, along the whole curve")


def build_tangential(tangential: dict, where: str) -> Tangential:
    """The tangential velocity of the ``tangential`` section."""
    kind = tangential["kind"]
    if kind != "curvature-adjusted":
        return Tangential(kind)
    shape = shape_function(tangential["shape"], epsilon=tangential["epsilon"],
                           p=tangential["p"], phi=tangential.get("phi"),
                           where=f"{where}: tangential.phi")
    if tangential["shape"] == "expression":
        # Definition 1: phi is even, positive for k != 0 and nondecreasing for k > 0.
        k = np.concatenate([-np.logspace(3, -3, 61), np.logspace(-3, 3, 61)])
        with np.errstate(all="ignore"):
            values = np.broadcast_to(np.asarray(shape.phi.evaluate(k=k), dtype=float), k.shape)
        bad = ~(np.isfinite(values) & (values > 0))
        if bad.any():
            raise case_error(where, "tangential.phi", tangential["phi"],
                             f"must be a finite positive shape function of k (Definition 1), but "
                             f"phi({k[bad][0]:.3g}) = {values[bad][0]:.3g}")
    return Tangential(kind, shape, tangential["kappa1"], tangential["kappa2"])


def _formula(value, variables: dict, where: str, key: str) -> float:
    if value is None:
        return 0.0
    if isinstance(value, str):
        result = float(parse_expression(value, tuple(variables), where=f"{where}: {key}")
                       .evaluate(**variables))
    else:
        result = float(value)
    if not (result > 0 and math.isfinite(result)):
        raise case_error(where, key, value, f"gives {result!r}: must be > 0")
    return result


def build_topology(topology: dict, initial: InitialCurves) -> TopologyControl:
    """The topological changes of the ``topology`` section and ``curve.spacing``.

    Values that depend on the initial curves (the default ``min_area``, the spacing of a
    formula) are fixed here, from the case's initial state, so that a resumed run uses the
    same ones.
    """
    from flow.topology_work import default_min_area

    min_area = topology["min_area"]
    if min_area is None:
        min_area = float(default_min_area(initial.state.x, initial.state.offsets))
    return TopologyControl(split=topology["split"], merge=topology["merge"],
                           distance=topology["distance"], min_points=topology["min_points"],
                           min_area=min_area, spacing=initial.spacing,
                           tolerance=topology["tolerance"])
def _check_steps(step: Any, tau: float, end: float, n: int, min_step: float, where: str) -> None:
    """A fixed step is at least ``time.min_step`` and the run needs at most :data:`MAX_STEPS`."""
    gives = "" if not isinstance(step, str) else f"gives {tau:g} for N = {n}: "
    if tau < min_step:
        raise case_error(where, "time.step", step, f"{gives}below time.min_step = {min_step:g} "
                         "(a step below it is a breakdown): raise time.step")
    if math.isfinite(end) and end / tau > MAX_STEPS:
        raise case_error(where, "time.step", step, f"{gives}the run needs time.end / time.step = "
                         f"{end:g} / {tau:g} = {end / tau:.3g} steps: at most {MAX_STEPS:.0e} "
                         "(raise time.step or lower time.end)")


def check_snapshots(time: TimeControl, cadence: Cadence, where: str) -> None:
    """A run writes at most :data:`MAX_SNAPSHOTS` snapshots, where the count is known before.

    The count is ``time.end / output.every``, or ``time.end / time.step / output.every_steps``
    with a fixed step. Without ``time.end`` (a stopping rule) or with an adaptive step and
    ``every_steps``, it is at most one per step and the steps are at most ``time.max_steps``.
    """
    end = time.end
    if not math.isfinite(end):
        return
    if cadence.every is not None and end / cadence.every > MAX_SNAPSHOTS:
        raise case_error(where, "output.every", cadence.every, f"the run writes time.end / "
                         f"output.every = {end:g} / {cadence.every:g} = {end / cadence.every:.3g} "
                         f"snapshots: at most {MAX_SNAPSHOTS} (raise output.every)")
    if cadence.every_steps is not None and time.step is not None:
        count = end / time.step / cadence.every_steps
        if count > MAX_SNAPSHOTS:
            raise case_error(where, "output.every_steps", cadence.every_steps,
                             f"the run writes time.end / time.step / output.every_steps = "
                             f"{count:.3g} snapshots: at most {MAX_SNAPSHOTS} (raise "
                             "output.every_steps)")


def _check_extent(x: np.ndarray, where: str, key: str, value: Any) -> None:
    """The initial vertices lie within :data:`MAX_COORDINATE` and span at least :data:`MIN_SIZE`."""
    if x.ndim != 2 or x.shape[0] == 0 or not np.all(np.isfinite(x)):
        return  # reported with the vertex by _usable_polygon
    largest = float(np.abs(x).max())
    if largest > MAX_COORDINATE:
        raise case_error(where, key, value, f"the initial curve reaches |x| = {largest:.3g}: "
                         f"coordinates must be within {MAX_COORDINATE:g} (rescale the curve)")
    # Column by column: a reduction along axis 0 of an (N, 2) array is ~20x slower.
    extent = max(float(np.ptp(x[:, k])) for k in range(x.shape[1]))
    if 0 < extent < MIN_SIZE:  # 0: fewer than 3 distinct points, said by _usable_polygon
        raise case_error(where, key, value, f"the initial curve spans {extent:.3g}: it must span "
                         f"at least {MIN_SIZE:g} (rescale the curve)")


def build_time(time: dict, n: int, where: str) -> TimeControl:
    """The time control of the ``time`` section; ``n`` is the ``N`` of its formulas."""
    step = time["step"]
    tau = None
    end = time["end"] if time["end"] is not None else math.inf
    if step != "adaptive":
        tau = _formula(step, {"N": float(n)}, where, "time.step")
        if time["tolerance"] is None:  # with a tolerance the step is only the first guess
            _check_steps(step, tau, end, n, time["min_step"], where)
    env = {"N": float(n), "tau": tau if tau is not None else 0.0}
    return TimeControl(
        step=tau, lam=time["lambda"], end=end,
        stop_area_ratio=_formula(time["stop_area_ratio"], env, where, "time.stop_area_ratio"),
        vanish_area_ratio=time["vanish_area_ratio"],
        stop_stationary=_formula(time["stop_stationary"], env, where, "time.stop_stationary"),
        max_steps=time["max_steps"], collapse_ratio=time["collapse_ratio"],
        min_step=time["min_step"], tolerance=time["tolerance"] or 0.0)


def load_case(path: str | Path, overrides: Sequence[str] | Mapping[str, Any] = (),
              *, output: str | Path | None = None) -> Case:
    """Read, validate and build a case.

    Parameters
    ----------
    path : str or Path
        A case directory (holding ``case.yaml``) or a case file.
    overrides : sequence of ``'key.path=value'`` or mapping
        Values that replace the file's for this run (``--set``).
    output : str or Path, optional
        Output directory (``--output``); default ``output.directory`` inside the case directory.

    Raises
    ------
    CaseError
        The file, the key path, the value and the rule of the first problem found.
    """
    file = case_file(path)
    where = display_path(file)
    document = read_document(file, where)
    if not (isinstance(document, dict) and overrides):
        return build_case(document, file, where, output=output)
    document = apply_overrides(document, overrides)
    items = overrides.items() if isinstance(overrides, Mapping) else map(parse_override,
                                                                         overrides)
    given = {key for key, _ in items}
    try:
        return build_case(document, file, where, output=output)
    except CaseError as err:
        # A value that came from --set is reported as --set's, not the case file's.
        if err.file == where and any(err.key == key or err.key.startswith((key + ".", key + "["))
                                     for key in given):
            raise CaseError("--set", err.key, err.value, err.rule) from None
        raise


def _usable_polygon(x: np.ndarray, where: str, key: str, value: Any,
                    embedded: bool = True) -> np.ndarray:
    """The counter-clockwise polygon of ``x``, or a CaseError saying why it cannot start a run.

    ``embedded``: refuse a self-intersection (off for curves that cross themselves).
    """
    from flow.kernels import find_self_intersection

    try:
        return prepare_polygon(x, check_intersection=embedded)[0]
    except GeometryError as err:
        rule = str(err)
        xs = np.ascontiguousarray(x, dtype=float)
        if xs.ndim == 2 and xs.shape[1] == 2 and np.all(np.isfinite(xs)):
            distinct = np.unique(xs, axis=0).shape[0]
            edges = np.hypot(*(xs - np.roll(xs, 1, axis=0)).T)
            if distinct < 3:
                rule = f"it has {distinct} distinct points: a closed curve needs at least 3"
            elif distinct == xs.shape[0] and np.all(edges > 0) and xs.shape[0] >= 4:
                i, j = find_self_intersection(xs)
                if i >= 0:
                    rule = (f"it self-intersects: edges {i} and {j} cross (edge i joins "
                            f"vertices i-1 and i); the initial curve must be simple")
        raise case_error(where, key, value, f"the initial curve is not usable: {rule}") from None


def _usable_open(x: np.ndarray, where: str, key: str, value: Any) -> np.ndarray:
    """The open polyline ``x``, or a CaseError saying why it cannot start a run."""
    from flow.kernels import find_intersection_of

    x = np.ascontiguousarray(x, dtype=float)
    rule = None
    if x.ndim != 2 or x.shape[1] != 2 or x.shape[0] < 3:
        rule = (f"it has {max(x.shape[0] - 1, 0)} edge(s): an open curve needs at least 2 "
                "(3 points)")
    elif not np.all(np.isfinite(x)):
        rule = "it has points that are not finite numbers"
    else:
        edges = np.hypot(*np.diff(x, axis=0).T)
        if np.any(edges == 0.0):
            i = int(np.argmax(edges == 0.0)) + 1
            rule = f"edge {i} has length 0 (points {i - 1} and {i} coincide)"
        else:
            i, j = find_intersection_of(x, np.array([0, x.shape[0]], dtype=np.int64),
                                        np.zeros(1, dtype=np.bool_))
            if i >= 0:
                rule = (f"it self-intersects: edges {i} and {j} cross (edge i joins points i-1 "
                        "and i); the initial curve must be simple")
    if rule is not None:
        raise case_error(where, key, value, f"the initial curve is not usable: {rule}")
    return x


def build_ends(resolved: dict, initial: InitialCurves, where: str) -> dict[int, tuple]:
    """The end conditions of the open curves of a case, by curve id, checked at ``t = 0``.

    Raises
    ------
    CaseError
        Naming the end (``curve.ends.start``, ...) whose point misses its condition.
    """
    from flow import ends as end_conditions

    state = initial.state
    sections = curve_sections(resolved)
    out = {}
    for c in range(state.curves):
        name, curve = sections[initial.sections[c]]
        if curve["closed"]:
            continue
        pair = []
        for side in ("start", "end"):
            spec = curve["ends"][side]
            key = f"{name}.ends.{side}"
            condition = spec["condition"]
            try:
                if condition == "fixed":
                    end = end_conditions.fixed()
                elif condition == "moving":
                    end = end_conditions.End(
                        "moving",
                        x1=parse_expression(str(spec["x1"]), ("t",), where=f"{where}: {key}.x1"),
                        x2=parse_expression(str(spec["x2"]), ("t",), where=f"{where}: {key}.x2"))
                elif spec["wall"] == "line":
                    end = end_conditions.slide_line(spec["point"], spec["direction"],
                                                    spec["angle"])
                else:
                    end = end_conditions.slide_circle(spec["center"], spec["radius"],
                                                      spec["angle"])
            except FlowError as err:
                raise case_error(where, key, ..., str(err)) from None
            problem = end_conditions.violation(end, state.curve(c), side == "end", 0.0)
            if problem is not None:
                raise case_error(where, key, ..., f"violates its {condition} condition at t = 0: "
                                 f"{problem}")
            pair.append(end)
        out[int(state.ids[c])] = tuple(pair)
    return out


def _crossing_point(x: np.ndarray, offsets: np.ndarray, i: int, j: int) -> tuple[float, float]:
    """Where global edges ``i`` and ``j`` (each ending at its point) meet."""
    def segment(e: int) -> tuple[np.ndarray, np.ndarray]:
        c = int(np.searchsorted(offsets, e, side="right") - 1)
        start = e - 1 if e > offsets[c] else offsets[c + 1] - 1
        return x[start], x[e]

    (p, p2), (q, q2) = segment(i), segment(j)
    r, s = p2 - p, q2 - q
    denom = r[0] * s[1] - r[1] * s[0]
    if denom == 0.0:  # collinear overlap: a shared point
        return float(q[0]), float(q[1])
    u = ((q - p)[0] * s[1] - (q - p)[1] * s[0]) / denom
    point = p + u * r
    return float(point[0]), float(point[1])


@dataclass(frozen=True)
class InitialCurves:
    """The initial curves of a case (:func:`build_curves`).

    Attributes
    ----------
    state : State
        Checked (each simple unless ``embedded`` says otherwise, all disjoint) and oriented by
        nesting: an outer boundary counter-clockwise, a hole clockwise.
    reversed : tuple of bool
        Per curve, whether the input ran the other way and was reversed.
    turning : tuple of float
        Per curve, the total turning of the tangent the run keeps (+-2 pi m).
    embedded : tuple of bool
        Per curve, whether it is simple (self-intersections are a breakdown).
    spacing : float or None
        The smallest target edge length of the curves (``curve.spacing``), None if unset.
    """

    state: State
    reversed: tuple[bool, ...]
    turning: tuple[float, ...]
    embedded: tuple[bool, ...]
    spacing: float | None = None
    sections: tuple[int, ...] = ()


def build_curves(document: Any, resolved: dict, where: str, directory: Path) -> InitialCurves:
    """The initial curves of a case: each checked simple, all disjoint, the closed ones oriented
    by nesting; an open curve runs as given, from its first point to its last."""
    from flow.geometry import compute_total_turning
    from flow.kernels import find_intersection_of

    sections = curve_sections(resolved)
    if "curves" in resolved:
        raw = document["curves"]
    else:
        raw = [document.get("curve") if isinstance(document, dict) else None]
    polygons: list[np.ndarray] = []
    names: list[str] = []
    embedded: list[bool] = []
    turns: list[int | None] = []
    spacings: list[tuple[str, Any]] = []  # (key, formula) per polygon
    closed: list[bool] = []
    owner: list[int] = []  # the section of each polygon
    for number, ((name, curve), given) in enumerate(zip(sections, raw, strict=True)):
        points_given = isinstance(given, dict) and "points" in given
        key, value = (f"{name}.file", curve["file"]) if curve["type"] == "file" else (name, ...)
        simple = curve["embedded"]
        is_closed = curve["closed"]

        def usable(x, label, is_closed=is_closed, simple=simple, value=value):
            if is_closed:
                return _usable_polygon(x, where, label, value, simple)
            return _usable_open(x, where, label, value)

        def add(x, label, name=name, curve=curve, is_closed=is_closed, simple=simple,
                number=number) -> None:
            polygons.append(np.ascontiguousarray(x, dtype=float))
            names.append(label)
            embedded.append(simple)
            turns.append(curve["turning_number"])
            spacings.append((f"{name}.spacing", curve["spacing"]))
            closed.append(is_closed)
            owner.append(number)

        resample = _resample_closed if is_closed else _resample_open
        try:
            if curve["type"] == "file":
                pieces = read_curves_at(directory, curve["file"], where, curve["closed"])
                for k, x in enumerate(pieces):
                    label = key if len(pieces) == 1 else f"{key} (polyline {k})"
                    _check_extent(x, where, label, value)
                    usable(x, label)  # the file's own polygon
                    if points_given:
                        x = resample(x, curve["points"])
                        usable(x, label)
                    add(x, label)
                if not points_given:
                    curve["points"] = int(sum(p.shape[0] for p in pieces))
            else:
                x = build_curve(curve, where, directory)
                _check_extent(x, where, key, value)
                usable(x, key)
                add(x, name)
        except ExpressionError as err:
            raise case_error(where, name, ..., str(err)) from None
        except FlowError as err:
            if isinstance(err, CaseError):
                raise
            raise case_error(where, name, ..., str(err)) from None
    state = State.from_curves(polygons, closed=closed)
    if state.curves > 1 and all(embedded):
        i, j = find_intersection_of(state.x, state.offsets, state.closed)
        if i >= 0:
            ci = int(np.searchsorted(state.offsets, i, side="right") - 1)
            cj = int(np.searchsorted(state.offsets, j, side="right") - 1)
            p1, p2 = _crossing_point(state.x, state.offsets, i, j)
            rule = (f"crosses {names[cj]} at ({p1:.6g}, {p2:.6g}): initial curves must be "
                    "disjoint" if ci != cj else f"self-intersects at ({p1:.6g}, {p2:.6g})")
            raise case_error(where, names[ci], ..., rule)
    # Closed curves are oriented by their nesting among the closed ones; an open curve runs
    # as given, from its first point to its last.
    loops = [c for c in range(state.curves) if state.closed[c]]
    oriented, turned = orient_by_nesting([state.curve(c) for c in loops])
    curves = [state.curve(c) for c in range(state.curves)]
    flipped = [False] * state.curves
    for c, x, flip in zip(loops, oriented, turned, strict=True):
        curves[c] = x
        flipped[c] = flip
    turning = []
    for c, (x, given, name) in enumerate(zip(curves, turns, names, strict=True)):
        if not closed[c]:
            turning.append(0.0)  # an open curve keeps no total turning
            continue
        total = compute_total_turning(x)
        m = round(abs(total) / (2.0 * np.pi))
        if given is not None and given != m:
            raise case_error(where, f"{name}.turning_number", given, f"the initial curve's tangent "
                             f"turns {total / (2 * np.pi):.4g} times, not {given}")
        turning.append(float(np.copysign(2.0 * np.pi * m, total)))
    spacing = [_formula(value, {"L": _polyline_length(x, closed[c])}, where, key)
               for c, ((key, value), x) in enumerate(zip(spacings, curves, strict=True))
               if value is not None]
    return InitialCurves(State.from_curves(curves, closed=closed), tuple(flipped),
                         tuple(turning), tuple(embedded), min(spacing) if spacing else None,
                         tuple(owner))


def _polyline_length(x: np.ndarray, closed: bool) -> float:
    steps = x - np.roll(x, 1, axis=0) if closed else np.diff(x, axis=0)
    return float(np.hypot(*steps.T).sum())


def _check_counts_early(document: Any, resolved: dict, where: str) -> None:
    """The step and snapshot counts, before any curve is built, when every N is known.

    They depend on N only (the finest curve's, as in :func:`build_case`): a case with 1e6
    points and 1e13 steps is refused without building its points. A curve file without
    ``points`` has its N from the file: checked after it is read.
    """
    raw = document.get("curves") if "curves" in resolved else [document.get("curve")]
    sizes = []
    for (_, curve), given in zip(curve_sections(resolved), raw or [], strict=False):
        if curve["type"] == "file" and not (isinstance(given, dict) and "points" in given):
            return
        sizes.append(int(curve["points"]))
    if sizes:
        out = resolved["output"]
        check_snapshots(build_time(resolved["time"], max(sizes), where),
                        Cadence(every=out["every"], every_steps=out["every_steps"]), where)


def build_case(document: Any, file: Path, where: str, *, output: str | Path | None = None) -> Case:
    """Validate an already loaded document (see :func:`load_case`)."""
    directory = file.parent
    resolved = resolve_case(document, where, directory)
    _check_counts_early(document, resolved, where)
    initial = build_curves(document, resolved, where, directory)
    state = initial.state
    ends = build_ends(resolved, initial, where)
    law = build_law(resolved["velocity"], where, directory)
    if law.surface is not None:
        for c in range(state.curves):
            _check_surface(law, resolved["velocity"], state.curve(c), where)
    tangential = build_tangential(resolved["tangential"], where)
    # N in time formulas: the points of the finest curve (one curve: its N).
    time = build_time(resolved["time"], int(state.sizes.max()), where)
    out = resolved["output"]
    if output is None:
        output_dir = inside(directory, out["directory"], where, "output.directory")
    else:
        output_dir = Path(output).resolve()
    cadence = Cadence(every=out["every"], every_steps=out["every_steps"])
    check_snapshots(time, cadence, where)
    return Case(file=file, resolved=resolved, state=state, law=law, tangential=tangential,
                time=time, cadence=cadence, fields=tuple(out["fields"]), output_dir=output_dir,
                reversed_curves=initial.reversed, turning=initial.turning,
                embedded=initial.embedded,
                topology=build_topology(resolved["topology"], initial), ends=ends)


def starter_case() -> str:
    """A commented starter ``case.yaml`` (``flow new``)."""
    return STARTER


STARTER = """\
# A flow case: a closed plane curve moving by beta = w(x, nu, k) k + F(x, nu),
# with grid points steered by the curvature adjusted tangential velocity of
# Sevcovic & Yazaki (2011). Run it with `flow run THIS_DIRECTORY`.
name: starter
curve:
  type: fig3-left          # circle | ellipse | fig3-left | fig3-right | parametric | file
  points: 100              # N
  placement: uniform       # uniform (x_i = z(i/N)) | shape-function | crystalline
velocity:
  law: curvature           # curvature | power | affine | anisotropic | forced | position |
                           # geodesic | sharp-image | expression | surface
tangential:
  kind: curvature-adjusted # none | curvature-adjusted | crystalline
  shape: smoothed          # uniform | smoothed | abs | power | sqrt | expression
  epsilon: 0.1
  kappa1: 100
  kappa2: 100
time:
  step: 0.1 * N**-2        # a number, a formula in N, or adaptive
  stop_area_ratio: 10 * tau  # stop when A/A0 < delta (formula in N and tau)
  end: 2.0
output:
  every: 0.001             # snapshot cadence in simulation time (tau-hat)
"""
