"""The input files of a case: curve files (tables and polyline meshes) and images.

Every file is checked before it is read: it stays inside the case directory
(:func:`inside`), it is at most :data:`MAX_INPUT_BYTES`, an image has at most
:data:`MAX_IMAGE_PIXELS` (read from its header before it is decoded). Curve files may hold
several curves (:func:`read_curves`). A problem is a :func:`flow.schema.case_error` line
naming the case file, the key (``curve.file``, ``velocity.image``) and the path.
"""

from __future__ import annotations

import contextlib
import io
import math
import warnings
from pathlib import Path

import numpy as np

from flow import laws
from flow.loading import read_bytes, read_text
from flow.schema import (
    MAX_CURVES,
    MAX_POINTS,
    case_error,
)


def inside(directory: Path, relative: str, where: str, key: str) -> Path:
    path = (directory / relative).resolve()
    base = directory.resolve()
    if base not in path.parents:
        rule = ("must be a subdirectory of the case directory, not the case directory itself"
                if path == base else "must stay inside the case directory (a relative path "
                "such as 'output'); use --output DIR to write elsewhere")
        raise case_error(where, key, relative, rule)
    return path


def _check_input_file(path: Path, given: str, where: str, key: str) -> None:
    if not path.exists():
        raise case_error(where, key, given, "file not found (paths are relative to the case "
                         "directory)")
    if not path.is_file():
        raise case_error(where, key, given, "is not a file")
    if path.stat().st_size == 0:
        raise case_error(where, key, given, "is an empty file")


@contextlib.contextmanager
def _quiet_vtk():
    """No VTK messages on stderr and no reader warnings while a user's file is read."""
    from vtkmodules.vtkCommonCore import vtkObject

    previous = vtkObject.GetGlobalWarningDisplay()
    vtkObject.GlobalWarningDisplayOff()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield
    finally:
        vtkObject.SetGlobalWarningDisplay(previous)


#: Largest curve file or image file (checked before it is read).
MAX_INPUT_BYTES = 64 * 1024 * 1024
#: The header names of the coordinate columns of a CSV/TXT curve file, and of its curve column.
COORDINATE_COLUMNS = (("x1", "x2"), ("x", "y"))
CURVE_COLUMN = "curve"
TABLE_SUFFIXES = (".csv", ".txt", ".dat", ".xy")


def _fields(line: str) -> list[str]:
    return line.replace(",", " ").replace(";", " ").split()


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _table_columns(header: str, number: int, given: str,
                   where: str) -> tuple[int, int, int | None, int]:
    """``(x1 column, x2 column, curve column or None, width)`` named by a header line."""
    names = [name.strip("\"'").strip().lower() for name in _fields(header)]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise case_error(where, "curve.file", given, f"line {number}: the header {header[:60]!r} "
                         f"names the column {repeated[0]!r} twice")
    found = [pair for pair in COORDINATE_COLUMNS if all(n in names for n in pair)]
    if len(found) != 1:
        rule = "names both x1, x2 and x, y" if found else "does not name the coordinate columns"
        raise case_error(where, "curve.file", given, f"line {number}: the header {header[:60]!r} "
                         f"{rule}: it must name x1, x2 (or x, y), and curve for several curves")
    first, second = found[0]
    curve = names.index(CURVE_COLUMN) if CURVE_COLUMN in names else None
    return names.index(first), names.index(second), curve, len(names)


def _read_table(path: Path, given: str, where: str) -> list[np.ndarray]:
    """The curves of a CSV/TXT file: ``x1, x2`` rows, one curve per value of a ``curve`` column.

    Fields are separated by commas, semicolons or blanks; ``#`` starts a comment line. A first
    line that is not all numbers is the header: it names the columns, ``x1, x2`` (or ``x, y``)
    and optionally ``curve`` (other columns, such as an index, are ignored). Without a header
    a row must hold exactly two numbers. The rows of one curve are contiguous, the curves in
    file order.
    """
    text = read_text(path, where, MAX_INPUT_BYTES, "a curve file", "curve.file", given)
    columns: tuple[int, int, int | None, int] | None = None
    curves: list[tuple[str, list[list[float]]]] = []
    seen: set[str] = set()
    rows = 0
    for number, line in enumerate(text.splitlines(), start=1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = _fields(line)
        if columns is None:
            header = not all(_is_number(p) for p in parts)
            if not header:
                columns = (0, 1, None, 2)
            else:
                columns = _table_columns(line, number, given, where)
                continue
        i1, i2, ic, width = columns
        if len(parts) != width:
            rule = (f"has {len(parts)} fields, the header names {width}" if header else
                    "must hold two numbers x1, x2 (a file with other columns needs a header "
                    "line naming x1, x2 or x, y)")
            raise case_error(where, "curve.file", given, f"line {number} ({line[:40]!r}) {rule}")
        try:
            x1, x2 = float(parts[i1]), float(parts[i2])
        except ValueError:
            raise case_error(where, "curve.file", given, f"line {number} ({line[:40]!r}) must hold "
                             "two numbers x1, x2") from None
        if not (math.isfinite(x1) and math.isfinite(x2)):
            raise case_error(where, "curve.file", given, f"line {number} ({line[:40]!r}): the "
                             "coordinates must be finite numbers")
        name = parts[ic] if ic is not None else ""
        if not curves or curves[-1][0] != name:
            if name in seen:
                raise case_error(where, "curve.file", given, f"line {number}: curve {name!r} "
                                 "appears again after other curves: the rows of a curve must be "
                                 "contiguous")
            if len(curves) >= MAX_CURVES:
                raise case_error(where, "curve.file", given, f"holds more than {MAX_CURVES} curves")
            seen.add(name)
            curves.append((name, []))
        curves[-1][1].append([x1, x2])
        rows += 1
        if rows > MAX_POINTS + MAX_CURVES:  # each curve may repeat its first point
            raise case_error(where, "curve.file", given, f"holds more than {MAX_POINTS} points")
    return [np.array(points, dtype=float).reshape(-1, 2) for _, points in curves]


def _line_cells(lines: np.ndarray, count: int, given: str, where: str) -> list[np.ndarray]:
    """The point ids of each cell of a VTK connectivity array ``[n, id_1..id_n, n, ...]``."""
    cells = []
    i = 0
    while i < lines.size:
        n = int(lines[i])
        ids = lines[i + 1:i + 1 + n]
        if n < 1 or ids.size != n:
            raise case_error(where, "curve.file", given, f"line cell {len(cells)} is malformed")
        if ids.min() < 0 or ids.max() >= count:
            raise case_error(where, "curve.file", given, f"line cell {len(cells)} refers to point "
                             f"{int(ids.max())}, but the mesh has {count} points")
        if len(cells) >= MAX_CURVES:
            raise case_error(where, "curve.file", given, f"holds more than {MAX_CURVES} line cells")
        cells.append(ids)
        i += 1 + n
    return cells


def _read_mesh(path: Path, given: str, where: str) -> list[np.ndarray]:
    """The curves of a polyline mesh: one per line cell, or its points in order without any."""
    import pyvista as pv

    size = path.stat().st_size
    if size > MAX_INPUT_BYTES:
        raise case_error(where, "curve.file", given, f"is {size} bytes: a curve file has at most "
                         f"{MAX_INPUT_BYTES} bytes")
    try:
        with _quiet_vtk():
            mesh = pv.read(path)
    except Exception as err:  # noqa: BLE001 - readers raise many types
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise case_error(where, "curve.file", given, f"cannot be read as a mesh: {first}") from None
    if isinstance(mesh, pv.MultiBlock) or not hasattr(mesh, "points"):
        raise case_error(where, "curve.file", given, "must hold polylines, not a multi-block set")
    points = np.asarray(mesh.points, dtype=float)
    if points.shape[0] == 0:
        raise case_error(where, "curve.file", given, "cannot be read as a mesh or holds no points")
    if not np.all(np.isfinite(points)):
        raise case_error(where, "curve.file", given, "has points that are not finite numbers")
    lines = getattr(mesh, "lines", None)
    if lines is not None and len(lines) > 0:
        cells = _line_cells(np.asarray(lines, dtype=np.int64), points.shape[0], given, where)
        return [points[ids, :2] for ids in cells]
    return [points[:, :2]]


def _ordinal(i: int) -> str:
    suffix = "th" if 10 <= i % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(i % 10, "th")
    return f"{i}{suffix}"


def read_curves(path: Path, given: str, where: str, closed: bool = True) -> list[np.ndarray]:
    """The curves of a curve file, each an (N_c, 2) array, in file order.

    Parameters
    ----------
    path : Path
        The file: CSV/TXT (``.csv``, ``.txt``, ``.dat``, ``.xy``; columns named by a header,
        see :func:`_read_table`) or a mesh pyvista reads (VTP, VTK, ...; one curve per line
        cell, or the points in order when it has no lines).
    given : str
        The path as written in the case (shown in errors).
    where : str
        The case file (shown in errors).

    Returns
    -------
    list of ndarray of shape (N_c, 2)
        One array per curve; a curve that repeats its first point at the end (a closed
        polyline written the VTK way) has the repeat removed. Each has at least 3 distinct
        points; together at most :data:`MAX_POINTS` points.

    Raises
    ------
    CaseError
        Naming ``curve.file``, the file and what is wrong (size, header, a row, a curve).
    """
    _check_input_file(path, given, where, "curve.file")
    if path.suffix.lower() in TABLE_SUFFIXES:
        curves = _read_table(path, given, where)
    else:
        curves = _read_mesh(path, given, where)
    if not curves:
        raise case_error(where, "curve.file", given, "holds no points")
    out = []
    for i, points in enumerate(curves):
        which = "" if len(curves) == 1 else f"its {_ordinal(i + 1)} curve "
        if not closed:  # an open curve runs from its first point to its last, as given
            if points.shape[0] < 3:
                raise case_error(where, "curve.file", given, f"{which}holds {points.shape[0]} "
                                 "point(s): an open curve needs at least 3 (2 edges)")
            out.append(np.ascontiguousarray(points, dtype=float))
            continue
        if points.shape[0] > 1 and np.array_equal(points[0], points[-1]):
            points = points[:-1]  # a closed polyline may repeat its first point
        distinct = np.unique(points, axis=0).shape[0] if points.size else 0
        if distinct < 3:
            raise case_error(where, "curve.file", given, f"{which}holds {distinct} distinct "
                             "points: a closed curve needs at least 3")
        out.append(np.ascontiguousarray(points, dtype=float))
    total = sum(c.shape[0] for c in out)
    if total > MAX_POINTS:
        raise case_error(where, "curve.file", given, f"holds {total} points: at most {MAX_POINTS}")
    return out


def read_points(directory: Path, given: str, where: str, closed: bool = True) -> np.ndarray:
    """The one curve of a curve file (see :func:`read_curves`)."""
    curves = read_curves_at(directory, given, where, closed)
    if len(curves) > 1:
        raise case_error(where, "curve.file", given, f"holds {len(curves)} curves: a case runs "
                         "one curve")
    return curves[0]


def read_curves_at(directory: Path, given: str, where: str,
                 closed: bool = True) -> list[np.ndarray]:
    """The polylines of a curve file: one per ``curve`` value or line cell (:func:`read_curves`)."""
    return read_curves(directory / given, given, where, closed)


#: Most pixels of an image (width x height, read from its header before it is decoded).
MAX_IMAGE_PIXELS = 2048 * 2048
#: Largest Gaussian smoothing of an image, in pixels (see :data:`flow.laws.MAX_SMOOTHING_PIXELS`).
MAX_SMOOTHING_PIXELS = laws.MAX_SMOOTHING_PIXELS


def _image_size(data: bytes, given: str, where: str) -> tuple[int, int]:
    """``(width, height)`` of the first frame, from the header (nothing is decoded)."""
    from PIL import Image, UnidentifiedImageError

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with Image.open(io.BytesIO(data)) as image:
                width, height = image.size
    except Image.DecompressionBombError:  # Pillow's own bound, far above ours
        raise case_error(where, "velocity.image", given, f"is more than "
                         f"{2 * (Image.MAX_IMAGE_PIXELS or 0)} pixels: at most {MAX_IMAGE_PIXELS} "
                         f"pixels ({math.isqrt(MAX_IMAGE_PIXELS)}x{math.isqrt(MAX_IMAGE_PIXELS)}); "
                         "downsample it") from None
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError):
        raise case_error(where, "velocity.image", given, "is not a readable image (PNG, JPEG, "
                         "TIFF, BMP, ...)") from None
    return int(width), int(height)


def load_image(path: Path, where: str, invert: bool, given: str | None = None) -> np.ndarray:
    """A grayscale image in [0, 1] (row 0 on top).

    The file size (:data:`MAX_INPUT_BYTES`) and the pixel count from the image header
    (:data:`MAX_IMAGE_PIXELS`) are checked before the image is decoded; only the first frame
    of a multi-frame file is read.
    """
    given = path.name if given is None else given
    _check_input_file(path, given, where, "velocity.image")
    data = read_bytes(path, where, MAX_INPUT_BYTES, "an image file", "velocity.image", given)
    width, height = _image_size(data, given, where)
    if width * height > MAX_IMAGE_PIXELS:
        raise case_error(where, "velocity.image", given, f"is {width}x{height} pixels: at most "
                         f"{MAX_IMAGE_PIXELS} pixels ({math.isqrt(MAX_IMAGE_PIXELS)}x"
                         f"{math.isqrt(MAX_IMAGE_PIXELS)}); downsample it")
    import imageio.v3 as iio

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            # From bytes: imageio's plugin probing leaves a file handle of a non-image open.
            # The pillow plugin: the decoder whose header was just checked.
            data = np.asarray(iio.imread(data, plugin="pillow", index=0), dtype=float)
    except Exception:  # noqa: BLE001 - image plugins raise many types
        raise case_error(where, "velocity.image", given, "is not a readable image (PNG, JPEG, "
                         "TIFF, BMP, ...)") from None
    if data.ndim == 3:
        data = data[..., :3].mean(axis=2) if data.shape[2] >= 3 else data[..., 0]
    if data.ndim != 2 or min(data.shape) < 2:
        raise case_error(where, "velocity.image", given,
                         f"must be a 2D image of at least 2x2 pixels, got shape {data.shape}")
    if not np.all(np.isfinite(data)):
        raise case_error(where, "velocity.image", given, "has pixels that are not finite numbers")
    top = float(data.max())
    if top > 1.0:
        data = data / (65535.0 if top > 255.0 else 255.0)
    return 1.0 - data if invert else data
