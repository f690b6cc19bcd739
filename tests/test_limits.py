"""Issue 11: every quantity an input controls has a bound checked before work starts.

One test per class of the hardening findings, each with several members of the class: huge
images and smoothing kernels (3), study sizes and table widths (8), scheduler addresses and
silent or foreign servers (9), CSV columns and several curves per file (10), the kernel
cache directory (11), ``--set`` values (12), case-file size, YAML 1.2 numbers, geometry,
step and snapshot counts, SIGTERM of a study (13). Errors are one line naming the file (or
``--set`` / ``flow study``), the key, the value and the rule.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import socketserver
import stat
import struct
import subprocess
import sys
import threading
import time
import tracemalloc
import zlib
from pathlib import Path

import numpy as np
import pytest
import yaml

from flow import cachedir, laws, study, study_execute
from flow.case import (
    MAX_CASE_BYTES,
    MAX_IMAGE_PIXELS,
    MAX_INPUT_BYTES,
    MAX_NODES,
    MAX_SNAPSHOTS,
    MAX_STEPS,
    load_case,
    parse_override,
    read_curves,
)
from flow.errors import CaseError, FlowError

DATA = Path(__file__).parent / "data"
ROOT = Path(__file__).resolve().parents[1]
FLOW = Path(sys.executable).parent / "flow"
TIME = "time: {end: 0.01}\n"
GOOD = "curve: {type: circle, points: 16}\n" + TIME


def write_case(directory: Path, text: str, **files: bytes) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    (directory / "case.yaml").write_text(text)
    for name, data in files.items():
        (directory / name.replace("__", ".")).write_bytes(data)
    return directory


def one_line(err: BaseException) -> str:
    text = str(err)
    assert "\n" not in text and len(text) < 500, text
    return text


_WARM: list[bool] = []


def _warm_up() -> None:
    """Import and compile what loading a case needs once, so that peaks measure the input."""
    if _WARM:
        return
    import tempfile

    with tempfile.TemporaryDirectory() as name:
        directory = write_case(Path(name) / "c", "curve: {type: file, file: s.csv}\n"
                               "velocity: {law: geodesic, image: s.png}\n" + TIME,
                               s__png=(DATA / "square.png").read_bytes(),
                               s__csv=(DATA / "square.csv").read_bytes())
        load_case(directory)
        import distributed  # noqa: F401 - the study
        import pyvista  # noqa: F401 - the mesh reader
    _WARM.append(True)


@contextlib.contextmanager
def peak_memory(limit: int):
    """Fail if Python and NumPy allocate more than ``limit`` bytes at once inside the block."""
    _warm_up()
    tracemalloc.start()
    try:
        yield
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < limit, f"peak {peak / 1e6:.1f} MB"


# --------------------------------------------------------------------------- 3: images


def png(width: int, height: int) -> bytes:
    """A PNG whose header claims width x height (its pixel data is a stub)."""
    def chunk(kind: bytes, data: bytes) -> bytes:
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 0,
                                                             0, 0, 0))
            + chunk(b"IDAT", zlib.compress(b"\0" * 64)) + chunk(b"IEND", b""))


def bmp(width: int, height: int) -> bytes:
    info = struct.pack("<IiiHHIIiiII", 40, width, height, 1, 8, 0, 0, 2835, 2835, 256, 0)
    palette = b"\0\0\0\0" * 256
    offset = 14 + len(info) + len(palette)
    return b"BM" + struct.pack("<IHHI", offset + 16, 0, 0, offset) + info + palette + b"\0" * 16


def gif(width: int, height: int) -> bytes:
    return (b"GIF89a" + struct.pack("<HHBBB", width, height, 0x80, 0, 0) + b"\0\0\0\xff\xff\xff"
            + b"," + struct.pack("<HHHHB", 0, 0, width, height, 0) + b"\x02\x02\x44\x01\x00;")


def real_png(width: int, height: int) -> bytes:
    import io

    from PIL import Image

    buffer = io.BytesIO()
    Image.new("L", (width, height)).save(buffer, format="PNG")
    return buffer.getvalue()


@pytest.mark.parametrize(("name", "data", "shown"), [
    ("bomb.png", png(12000, 12000), r"is 12000x12000 pixels"),
    ("wide.png", png(100_000, 100), r"is 100000x100 pixels"),
    ("huge.bmp", bmp(50000, 40000), r"is more than \d+ pixels"),
    ("screen.gif", gif(6000, 6000), r"is 6000x6000 pixels"),
    ("just-over.png", real_png(2049, 2048), r"is 2049x2048 pixels"),
], ids=["png-12000", "png-wide", "bmp-huge", "gif-6000", "png-just-over"])
@pytest.mark.parametrize("law", ["geodesic", "sharp-image"])
def test_images_over_the_pixel_bound_are_refused_before_decoding(tmp_path, monkeypatch, name,
                                                                   data, shown, law):
    directory = write_case(tmp_path / "c", f"velocity: {{law: {law}, image: {name}}}\n" + TIME,
                           **{name.replace(".", "__"): data})
    monkeypatch.chdir(tmp_path)
    with peak_memory(50_000_000), pytest.raises(CaseError) as info:
        load_case(directory)
    assert one_line(info.value).startswith(f"c/case.yaml: velocity.image = '{name}': ")
    import re

    assert re.search(shown + rf": at most {MAX_IMAGE_PIXELS} pixels \(2048x2048\); "
                     r"downsample it$", str(info.value)), str(info.value)


def test_an_image_at_the_pixel_bound_loads(tmp_path):
    directory = write_case(tmp_path / "c", "velocity: {law: sharp-image, image: edge.png}\n"
                           + TIME, edge__png=real_png(2048, 2048))
    assert load_case(directory).law.image.shape == (1, 2048, 2048)


def test_image_and_curve_files_over_the_size_bound_are_refused_unread(tmp_path, monkeypatch):
    directory = write_case(tmp_path / "c", "velocity: {law: geodesic, image: big.png}\n" + TIME)
    for name in ("big.png", "big.csv", "big.vtp"):
        with (directory / name).open("wb") as f:
            f.truncate(MAX_INPUT_BYTES + 1)  # sparse: nothing is written
    monkeypatch.chdir(tmp_path)
    cases = [("velocity: {law: geodesic, image: big.png}\n", "velocity.image = 'big.png'",
              "an image file"),
             ("curve: {type: file, file: big.csv}\n", "curve.file = 'big.csv'", "a curve file"),
             ("curve: {type: file, file: big.vtp}\n", "curve.file = 'big.vtp'", "a curve file")]
    for text, shown, what in cases:
        (directory / "case.yaml").write_text(text + TIME)
        with peak_memory(20_000_000), pytest.raises(CaseError) as info:
            load_case(directory)
        assert one_line(info.value) == (f"c/case.yaml: {shown}: is {MAX_INPUT_BYTES + 1} bytes: "
                                        f"{what} has at most {MAX_INPUT_BYTES} bytes")


@pytest.mark.parametrize(("image", "overrides", "sigma"), [
    ("tiny.png", ["velocity.smoothing=1e9"], "6.67e\\+08"),  # the reproducer: 2x2 image
    ("square.png", ["velocity.smoothing=20"], "107"),
    ("square.png", ["velocity.domain=[0, 0.001, 0, 0.001]"], "320"),
    ("square.png", ["velocity.smoothing=1e300"], "5.33e\\+300"),
])
def test_smoothing_kernels_over_the_bound_are_refused(tmp_path, monkeypatch, image, overrides,
                                                      sigma):
    directory = write_case(tmp_path / "c", f"velocity: {{law: geodesic, image: {image}}}\n"
                           + TIME, tiny__png=real_png(2, 2),
                           square__png=(DATA / "square.png").read_bytes())
    monkeypatch.chdir(tmp_path)
    with peak_memory(20_000_000), pytest.raises(CaseError) as info:
        load_case(directory, overrides)
    text = one_line(info.value)
    assert text.startswith(("--set: velocity.smoothing = ", "c/case.yaml: velocity.smoothing = "))
    assert "pixels of the " in text
    assert "at most 100 pixels (a Gaussian kernel of 801 pixels)" in text
    import re

    assert re.search(rf": is {sigma} pixels", text), text


def test_smoothing_at_the_bound_is_accepted_and_the_law_refuses_beyond(tmp_path):
    # square.png: 16 pixels over 3 units; sigma = smoothing / (3 / 16).
    directory = write_case(tmp_path / "c", "velocity: {law: geodesic, image: square.png}\n"
                           + TIME, square__png=(DATA / "square.png").read_bytes())
    law = load_case(directory, ["velocity.smoothing=18.75"]).law  # exactly 100 pixels
    assert law.image.shape == (3, 16, 16)
    with pytest.raises(FlowError, match=r"smoothing 18.76 is 100 pixels .*: at most 100"):
        laws.geodesic(np.zeros((16, 16)), [-1.5, 1.5, -1.5, 1.5], smoothing=18.76)


# --------------------------------------------------------------------------- 10: CSV columns


def circle(n: int = 12, r: float = 1.0, cx: float = 0.0) -> np.ndarray:
    u = 2 * np.pi * np.arange(n) / n
    return np.stack([cx + r * np.cos(u), r * np.sin(u)], axis=1)


def table(header: str | None, rows, sep: str = ",") -> str:
    lines = [] if header is None else [header]
    lines += [sep.join(str(v) for v in row) for row in rows]
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize(("header", "columns", "sep"), [
    ("i,x,y", lambda i, p: (i, p[0], p[1]), ","),
    ("x2,x1", lambda i, p: (p[1], p[0]), ","),
    ("id;Y;X", lambda i, p: (i, p[1], p[0]), ";"),
    ('"x","y","weight"', lambda i, p: (p[0], p[1], 7), ","),
    ("point x1 x2", lambda i, p: (i, p[0], p[1]), " "),
], ids=["i-x-y", "x2-x1", "id-Y-X", "quoted", "blank-separated"])
def test_a_header_names_the_coordinate_columns(tmp_path, header, columns, sep):
    x = circle() + [0.25, 0.0]
    path = tmp_path / "points.csv"
    path.write_text(table(header, [columns(i, p) for i, p in enumerate(x)], sep))
    curves = read_curves(path, "points.csv", "c/case.yaml")
    assert len(curves) == 1
    np.testing.assert_allclose(curves[0], x, rtol=0, atol=1e-15)


def test_the_reproducer_header_i_x_y_runs_with_x_and_y(tmp_path):
    x = circle(16, 0.5, 2.0)  # i would give a line x1 = i, far from this circle
    directory = tmp_path / "c"
    directory.mkdir()
    (directory / "p.csv").write_text(table("i,x,y", [(i, *p) for i, p in enumerate(x)]))
    (directory / "case.yaml").write_text("curve: {type: file, file: p.csv}\n" + TIME)
    np.testing.assert_allclose(load_case(directory).x0, x, atol=1e-15)


@pytest.mark.parametrize(("text", "rule"), [
    (table(None, [(0, 0, 0), (1, 0, 1), (1, 1, 2)]),
     r"line 1 \('0,0,0'\) must hold two numbers x1, x2 \(a file with other columns needs a "
     r"header line naming x1, x2 or x, y\)"),
    (table("i,a,b", [(0, 0, 0)]), r"line 1: the header 'i,a,b' does not name the coordinate "
     r"columns: it must name x1, x2 \(or x, y\), and curve for several curves"),
    (table("x1,y", [(0, 0)]), r"line 1: the header 'x1,y' does not name the coordinate "
     r"columns: .*"),
    (table("x,y,x1,x2", [(0, 0, 0, 0)]),
     r"line 1: the header 'x,y,x1,x2' names both x1, x2 and x, y: .*"),
    (table("x,x,y", [(0, 0, 0)]), r"line 1: the header 'x,x,y' names the column 'x' twice"),
    (table("i,x,y", [(0, 0, 0), (1, 1)]), r"line 3 \('1,1'\) has 2 fields, the header names 3"),
    (table("x,y", [(0, 0), ("nan", 1), (1, 1)]),
     r"line 3 \('nan,1'\): the coordinates must be finite numbers"),
    (table("x,y", [(0, 0), ("one", 1), (1, 1)]),
     r"line 3 \('one,1'\) must hold two numbers x1, x2"),
    ("# only a comment\nx,y\n", r"holds no points"),
], ids=["headerless-3-columns", "no-coordinate-names", "mixed-names", "both-pairs", "duplicate",
        "short-row", "nan", "word", "header-only"])
def test_bad_columns_are_refused(tmp_path, text, rule):
    path = tmp_path / "p.csv"
    path.write_text(text)
    with pytest.raises(CaseError, match=r"^c/case.yaml: curve.file = 'p.csv': " + rule + "$"):
        read_curves(path, "p.csv", "c/case.yaml")


def test_a_curve_column_gives_several_curves_in_file_order(tmp_path):
    a, b, c = circle(8), circle(5, 0.3, 3.0), circle(6, 0.2, -3.0)
    rows = [("b", *p) for p in a] + [("a", *p) for p in b] + [(7, *p) for p in c]
    rows.append((7, *c[0]))  # a closed polyline may repeat its first point
    path = tmp_path / "p.csv"
    path.write_text(table("curve,x,y", rows))
    curves = read_curves(path, "p.csv", "w")
    assert [k.shape for k in curves] == [(8, 2), (5, 2), (6, 2)]
    for got, want in zip(curves, (a, b, c), strict=True):
        np.testing.assert_allclose(got, want, atol=1e-15)


@pytest.mark.parametrize(("rows", "rule"), [
    ([("a", 0, 0), ("a", 1, 0), ("a", 0, 1), ("b", 5, 5), ("b", 6, 5), ("b", 5, 6),
      ("a", 0.5, 0.5)], r"line 8: curve 'a' appears again after other curves: the rows of a "
                        r"curve must be contiguous"),
    ([("a", 0, 0), ("a", 1, 0), ("a", 0, 1), ("b", 5, 5), ("b", 6, 5)],
     r"its 2nd curve holds 2 distinct points: a closed curve needs at least 3"),
    ([("a", 0, 0), ("a", 1, 0), ("a", 1, 1), ("b", 5, 5), ("b", 5, 5), ("b", 5, 5),
      ("b", 5, 5)], r"its 2nd curve holds 1 distinct points: a closed curve needs at least 3"),
])
def test_bad_curve_columns_are_refused(tmp_path, rows, rule):
    path = tmp_path / "p.csv"
    path.write_text(table("curve,x1,x2", rows))
    with pytest.raises(CaseError, match=r"curve.file = 'p.csv': " + rule + "$"):
        read_curves(path, "p.csv", "w")


@pytest.mark.parametrize("points", [None, 24])
def test_a_case_runs_every_curve_of_a_file(tmp_path, points):
    a, b = circle(7), circle(9, 0.2, 4.0)
    rows = [(1, *p) for p in a] + [(2, *p) for p in b]
    directory = tmp_path / "c"
    directory.mkdir()
    (directory / "p.csv").write_text(table("curve,x,y", rows))
    extra = "" if points is None else f", points: {points}"
    (directory / "case.yaml").write_text(f"curve: {{type: file, file: p.csv{extra}}}\n" + TIME)
    state = load_case(directory).state
    assert state.curves == 2
    if points is None:
        assert state.sizes.tolist() == [7, 9]
        np.testing.assert_allclose(state.curve(0), a, atol=1e-15)
        np.testing.assert_allclose(state.curve(1), b, atol=1e-15)
    else:
        assert state.sizes.tolist() == [points, points]


@pytest.mark.parametrize("suffix", [".vtp", ".vtk"])
def test_a_mesh_gives_one_curve_per_line_cell(tmp_path, suffix):
    import pyvista as pv

    a, b = circle(7), circle(9, 0.4, 3.0)
    points = np.vstack([a, b])
    points = np.column_stack([points, np.zeros(len(points))])
    # a closed as VTK writes it (first point repeated), b open in the connectivity
    lines = np.concatenate([[8, *range(7), 0], [9, *range(7, 16)]])
    path = tmp_path / f"curves{suffix}"
    pv.PolyData(points, lines=lines).save(path)
    curves = read_curves(path, path.name, "w")
    assert len(curves) == 2
    np.testing.assert_allclose(curves[0], a, atol=1e-12)
    np.testing.assert_allclose(curves[1], b, atol=1e-12)
    # A mesh without line cells is one curve through its points in order (as before).
    pv.PolyData(np.column_stack([a, np.zeros(7)])).save(tmp_path / f"p{suffix}")
    (only,) = read_curves(tmp_path / f"p{suffix}", "p", "w")
    np.testing.assert_allclose(only, a, atol=1e-12)


def test_the_single_curve_files_of_the_repository_still_read(tmp_path):
    for name, count in (("square.csv", 4), ("c_shape.csv", None), ("figure_eight.csv", None)):
        (curve,) = read_curves(DATA / name, name, "w")
        assert curve.shape[1] == 2 and (count is None or curve.shape[0] == count)


# --------------------------------------------------------------------------- 11: kernel cache


def test_a_new_cache_is_created_private(tmp_path, monkeypatch):
    root = tmp_path / "a" / "cache"
    monkeypatch.setenv("FLOW_CACHE_DIR", str(root))
    path = cachedir.kernel_cache_dir()
    assert path == root / "kernels" and path.is_dir()
    for directory in (tmp_path / "a", root, path):
        assert stat.S_IMODE(directory.stat().st_mode) == 0o700, directory
    assert cachedir.kernel_cache_dir() == path  # again: accepted as it is


def test_an_existing_readable_kernels_directory_is_tightened(tmp_path, monkeypatch):
    root = tmp_path / "cache"
    (root / "kernels").mkdir(parents=True, mode=0o755)
    os.chmod(root, 0o755)
    os.chmod(root / "kernels", 0o755)
    monkeypatch.setenv("FLOW_CACHE_DIR", str(root))
    assert stat.S_IMODE(cachedir.kernel_cache_dir().stat().st_mode) == 0o700
    assert stat.S_IMODE(root.stat().st_mode) == 0o755  # the user's own root is left alone


OTHER_UID = 65534  # nobody


def plant(tmp_path: Path, how: str) -> tuple[Path, str]:
    """A cache root under tmp_path made unsafe in one way; returns (root, expected message)."""
    root = tmp_path / "cache"
    kernels = root / "kernels"
    kernels.mkdir(parents=True, mode=0o700)
    os.chmod(root, 0o700)
    (kernels / "flow_kernel_0.py").write_text("import os  # planted\n")
    uid = os.geteuid()
    if how == "kernels-other-owner":
        os.chown(kernels, OTHER_UID, -1)
        return root, rf"{kernels} is owned by uid {OTHER_UID}, not by you \(uid {uid}\)"
    if how == "root-other-owner":
        os.chown(root, OTHER_UID, -1)
        return root, rf"{root} is owned by uid {OTHER_UID}, not by you"
    if how == "kernels-world-writable":
        os.chmod(kernels, 0o777)
        return root, rf"{kernels} is writable by its group and others \(mode 0777\)"
    if how == "kernels-group-writable":
        os.chmod(kernels, 0o770)
        return root, rf"{kernels} is writable by its group \(mode 0770\)"
    if how == "root-world-writable":
        os.chmod(root, 0o1777)
        return root, rf"{root} is writable by its group and others \(mode 1777\)"
    if how == "kernels-a-file":
        (kernels / "flow_kernel_0.py").unlink()
        kernels.rmdir()
        kernels.write_text("x")
        return root, rf"{kernels} is not a directory"
    if how == "kernels-foreign-link":
        kernels.rename(root / "mine")
        kernels.symlink_to(root / "mine")
        os.lchown(kernels, OTHER_UID, -1)
        return root, rf"{kernels} is a symbolic link owned by uid {OTHER_UID}"
    if how == "ancestor-world-writable":
        parent = tmp_path / "shared"
        parent.mkdir()
        (parent / "cache").mkdir(mode=0o700)
        os.chmod(parent, 0o777)  # no sticky bit: anyone may rename the cache root away
        return parent / "cache", (rf"{parent} \(above the cache root {parent / 'cache'}\) is "
                                  r"writable by its group and others without the sticky bit")
    if how == "ancestor-other-owner":
        parent = tmp_path / "theirs"
        parent.mkdir()
        (parent / "cache").mkdir(mode=0o700)
        os.chown(parent, OTHER_UID, -1)
        return parent / "cache", rf"{parent} \(above the cache root .*\) is owned by uid 65534"
    raise AssertionError(how)


PLANTS = ["kernels-other-owner", "root-other-owner", "kernels-world-writable",
          "kernels-group-writable", "root-world-writable", "kernels-a-file",
          "kernels-foreign-link", "ancestor-world-writable", "ancestor-other-owner"]
needs_root = pytest.mark.skipif(os.geteuid() != 0, reason="planting another user's directory "
                                "needs root")


@pytest.mark.parametrize("how", [pytest.param(h, marks=needs_root) if "other" in h
                                 or "foreign" in h else h for h in PLANTS])
def test_a_planted_cache_is_refused(tmp_path, monkeypatch, how):
    root, message = plant(tmp_path, how)
    monkeypatch.setenv("FLOW_CACHE_DIR", str(root))
    with pytest.raises(cachedir.CacheDirError, match=r"^kernel cache: " + message) as info:
        cachedir.kernel_cache_dir()
    assert isinstance(info.value, FlowError)
    one_line(info.value)
    assert "FLOW_CACHE_DIR" in str(info.value)


def test_the_temporary_fallback_is_private_and_checked(tmp_path, monkeypatch):
    blocker = tmp_path / "not-a-directory"
    blocker.write_text("")
    monkeypatch.delenv("FLOW_CACHE_DIR", raising=False)
    monkeypatch.setenv("HOME", str(blocker / "home"))  # ~/.cache cannot be created
    temporary = tmp_path / "tmp"
    temporary.mkdir()
    os.chmod(temporary, 0o1777)  # like /tmp: world-writable with the sticky bit
    monkeypatch.setattr("tempfile.tempdir", str(temporary))
    path = cachedir.kernel_cache_dir()
    assert path == temporary / f"flow-{os.geteuid()}" / "kernels"
    assert stat.S_IMODE(path.stat().st_mode) == 0o700
    assert stat.S_IMODE(path.parent.stat().st_mode) == 0o700
    if os.geteuid() == 0:
        # Another user got there first (the reproducer): refused, not used.
        os.chown(path, OTHER_UID, -1)
        with pytest.raises(cachedir.CacheDirError, match=r"is owned by uid 65534"):
            cachedir.kernel_cache_dir()
    os.chmod(temporary, 0o777)  # world-writable without the sticky bit: refused
    with pytest.raises(cachedir.CacheDirError, match=rf"{temporary} \(above the cache root"):
        cachedir.kernel_cache_dir()


def test_an_uncreatable_flow_cache_dir_is_an_error_not_a_fallback(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv("FLOW_CACHE_DIR", str(blocker / "cache"))
    with pytest.raises(cachedir.CacheDirError, match=r"^kernel cache: cannot create .*"
                                                      r"\(FLOW_CACHE_DIR\): Not a directory$"):
        cachedir.kernel_cache_dir()


# --------------------------------------------------------------------------- 12: --set limits


@pytest.mark.parametrize(("option", "message"), [
    ("description=" + "[" * 3000 + "]" * 3000,
     r"^--set: description: values are nested more than 16 levels deep$"),
    ("curve.center=" + "[" * 20 + "0" + "]" * 20,
     r"^--set: curve.center: values are nested more than 16 levels deep$"),
    ("curve.points=" + "9" * 5000,
     r"^--set: curve.points: a number has too many digits \(5000 characters at line 1; at "
     r"most 1000\)$"),
    ("time.end=" + "1" * 1001 + ".5", r"^--set: time.end: a number has too many digits"),
    ("description=[" + "1," * 20000 + "1]",
     rf"^--set: description: more than {MAX_NODES} values \(the limit of a case file\)$"),
    ("description=" + "x" * (MAX_CASE_BYTES + 1),
     rf"^--set: an option of {MAX_CASE_BYTES + 13} characters: at most {MAX_CASE_BYTES}$"),
    ("a.b.c.d.e=1", r"^--set: key 'a.b.c.d.e' must be a dotted case key like time.end "
                    r"\(words of letters, digits and _; at most 4 parts\)$"),
    ("time..end=1", r"^--set: key 'time..end' must be a dotted case key"),
    ("0\n0=\x08=", r"^--set: key '0\\n0' must be a dotted case key"),  # found by the fuzzer
    (" time.end = -1", r"^--set: time.end = -1: must be >= 0$"),
    ("time.end=\x08", r"^--set: time.end: YAML error: unacceptable character #x0008"),
    ("description=&a [*a]", r"^--set: description: a YAML alias refers to a collection that "
                            r"contains it"),
    ("curve.points=1:30", r"^--set: curve.points = '1:30': must be an integer$"),
    ("velocity.invert=yes", r"^--set: velocity.invert = 'yes': must be true or false$"),
    ("velocity.invert=on", r"^--set: velocity.invert = 'on': must be true or false$"),
    ("time.end=1e300", r"case.yaml: time.step = '0.1 \* N\*\*-2': gives 0.000390625 for N = 16: "
                       r"the run needs time.end / time.step = 1e\+300 / 0.000390625"),
])
def test_set_values_are_held_to_the_case_file_limits(tmp_path, option, message):
    directory = write_case(tmp_path / "c", GOOD)
    with peak_memory(50_000_000), pytest.raises(CaseError, match=message) as info:
        load_case(directory, [option])
    one_line(info.value)


def test_set_without_a_case_file_name_and_many_options(tmp_path):
    directory = write_case(tmp_path / "c", GOOD)
    with pytest.raises(CaseError, match=r"^--set: 1001 overrides: at most 1000$"):
        load_case(directory, ["time.end=1"] * 1001)
    # A value from the case file itself is still named by the case file.
    bad = write_case(tmp_path / "d", "curve: {type: circle, points: 2}\n" + TIME)
    with pytest.raises(CaseError, match=r"case.yaml: curve.points = 2: must be >= 3$"):
        load_case(bad, ["time.end=0.5"])
    assert parse_override("curve.center=[0x10, 0o10]") == ("curve.center", [16, 8])


@pytest.mark.parametrize("option", ["description=" + "[" * 3000 + "]" * 3000,
                                    "curve.points=" + "9" * 5000])
def test_set_reproducers_through_the_cli_exit_2_with_one_line(tmp_path, option):
    directory = write_case(tmp_path / "c", GOOD)
    done = subprocess.run([str(FLOW), "check", str(directory), "--set", option],
                          capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and done.stderr.startswith("flow: error: --set: ")
    assert "Traceback" not in done.stderr


# --------------------------------------------------------------------------- 13: case files


def test_oversized_case_files_are_refused_unread(tmp_path, monkeypatch):
    directory = tmp_path / "c"
    directory.mkdir()
    monkeypatch.chdir(tmp_path)
    file = directory / "case.yaml"
    with file.open("wb") as f:
        f.truncate(1 << 30)  # 1 GB, sparse
    with peak_memory(5_000_000), pytest.raises(CaseError) as info:
        load_case(directory)
    assert one_line(info.value) == (f"c/case.yaml: is {1 << 30} bytes: a case or study file "
                                    f"has at most {MAX_CASE_BYTES} bytes")
    file.write_text("description: '" + "x" * MAX_CASE_BYTES + "'\n")
    with pytest.raises(CaseError, match=r"^c/case.yaml: is \d+ bytes: a case or study file"):
        load_case(directory)


@pytest.mark.parametrize("body", [
    "[" + "1," * 120_000 + "1]",  # just under the byte bound, 120k values
    "{" + ", ".join(f"k{i}: {i}" for i in range(12_000)) + "}",
    "- " + "\n- ".join("a" for _ in range(60_000)),
], ids=["flow-list", "flow-mapping", "block-list"])
def test_documents_with_many_values_are_refused_while_composed(tmp_path, body):
    directory = tmp_path / "c"
    directory.mkdir()
    text = "description: x\nname: " + body + "\n" if not body.startswith("-") else body + "\n"
    assert len(text) <= MAX_CASE_BYTES
    (directory / "case.yaml").write_text(text)
    with peak_memory(40_000_000), pytest.raises(CaseError) as info:
        load_case(directory)
    assert one_line(info.value).endswith(f"more than {MAX_NODES} values (the limit of a case "
                                         "file)")


@pytest.mark.parametrize(("text", "key", "value"), [
    ("curve: {type: circle, points: 0o20}\n", "points", 16),
    ("curve: {type: circle, points: 0x10}\n", "points", 16),
    ("curve: {type: circle, points: 010}\n", "points", 10),  # YAML 1.1: 8
    ("curve: {type: circle, points: 1e2}\n", "points", 100),
    ("curve: {type: circle, points: +12}\n", "points", 12),
    ("curve: {type: circle, radius: .5}\n", "radius", 0.5),
])
def test_numbers_are_read_as_yaml_1_2(tmp_path, text, key, value):
    directory = write_case(tmp_path / "c", text + TIME)
    assert load_case(directory).resolved["curve"][key] == value


@pytest.mark.parametrize(("text", "message"), [
    ("curve: {type: circle, radius: 1e300}\n", r"curve.radius = 1e\+300: must be <= 1e\+06"),
    ("curve: {type: circle, radius: 1e-300}\n", r"curve.radius = 1e-300: must be >= 1e-06"),
    ("curve: {type: ellipse, a: 1e7}\n", r"curve.a = 10000000.0: must be <= 1e\+06"),
    ("curve: {type: ellipse, b: 1e-9}\n", r"curve.b = 1e-09: must be >= 1e-06"),
    ("curve: {type: circle, center: [1e300, 0]}\n",
     r"curve.center\[0\] = 1e\+300: must be <= 1e\+06"),
    ("curve: {type: circle, center: [0, -2e6]}\n",
     r"curve.center\[1\] = -2000000.0: must be >= -1e\+06"),
    ("curve: {type: parametric, x1: '1e300*cos(2*pi*u)', x2: 'sin(2*pi*u)'}\n",
     r"curve: the initial curve reaches \|x\| = 1e\+300: coordinates must be within 1e\+06"),
    ("curve: {type: parametric, x1: '1e-9*cos(2*pi*u)', x2: '1e-9*sin(2*pi*u)'}\n",
     r"curve: the initial curve spans 2e-09: it must span at least 1e-06"),
    ("curve: {type: file, file: far.csv}\n",
     r"curve.file = 'far.csv': the initial curve reaches \|x\| = 1e\+12"),
    ("velocity: {law: sharp-image, image: square.png, domain: [-1e300, 1e300, 0, 1]}\n",
     r"velocity.domain\[0\] = -1e\+300: must be >= -1e\+06"),
    ("velocity: {law: sharp-image, image: square.png, domain: [0, 1e-9, 0, 1]}\n",
     r"velocity.domain = \[0, 1e-09, 0, 1\]: must be at least 1e-06 wide and high"),
], ids=["radius-huge", "radius-tiny", "a-huge", "b-tiny", "center-huge", "center-far",
        "parametric-huge", "parametric-tiny", "file-huge", "domain-huge", "domain-tiny"])
def test_geometry_out_of_bounds_is_refused_by_check(tmp_path, monkeypatch, text, message):
    directory = write_case(tmp_path / "c", text + TIME,
                           far__csv=b"x,y\n0,0\n1e12,0\n0,1\n",
                           square__png=(DATA / "square.png").read_bytes())
    monkeypatch.chdir(tmp_path)
    with pytest.raises(CaseError, match=r"^c/case.yaml: " + message) as info:
        load_case(directory)
    one_line(info.value)


@pytest.mark.parametrize(("time_", "output", "message"), [
    ("{end: 1, step: 1.0e-300}", "{}",
     r"time.step = 1e-300: below time.min_step = 1e-14 \(a step below it is a breakdown\): "
     r"raise time.step$"),
    ("{stop_area_ratio: 0.5, step: 1.0e-300}", "{}", r"time.step = 1e-300: below time.min_step"),
    ("{end: 100, step: '1e-8*N/N'}", "{}",
     r"time.step = '1e-8\*N/N': gives 1e-08 for N = 16: the run needs time.end / time.step = "
     r"100 / 1e-08 = 1e\+10 steps: at most 1e\+09 \(raise time.step or lower time.end\)$"),
    ("{end: 1.0e+6, step: 1.0e-4}", "{}", r"time.step = 0.0001: .* = 1e\+10 steps"),
    ("{end: 1, max_steps: 2000000000}", "{}", r"time.max_steps = 2000000000: must be <= "
                                              r"1000000000$"),
    ("{end: 1}", "{every: 1.0e-300}",
     r"output.every = 1e-300: the run writes time.end / output.every = 1 / 1e-300 = 1e\+300 "
     r"snapshots: at most 100000 \(raise output.every\)$"),
    ("{end: 1}", "{every: 1.0e-6}", r"output.every = 1e-06: .* = 1e\+06 snapshots"),
    ("{end: 10, step: 1.0e-5}", "{every_steps: 1}",
     r"output.every_steps = 1: the run writes time.end / time.step / output.every_steps = "
     r"1e\+06 snapshots: at most 100000 \(raise output.every_steps\)$"),
], ids=["step-tiny", "step-tiny-no-end", "steps-formula", "steps-long-end", "max-steps",
        "every-tiny", "every-small", "every-steps"])
def test_step_and_snapshot_counts_over_the_bound_are_refused(tmp_path, monkeypatch, time_, output,
                                                              message):
    directory = write_case(tmp_path / "c", f"curve: {{type: circle, points: 16}}\ntime: {time_}\n"
                           f"output: {output}\n")
    monkeypatch.chdir(tmp_path)
    with pytest.raises(CaseError, match=r"^c/case.yaml: " + message):
        load_case(directory)
    assert MAX_STEPS == 10**9 and MAX_SNAPSHOTS == 100_000


def test_counts_at_the_bounds_are_accepted(tmp_path):
    directory = write_case(tmp_path / "c", "curve: {type: circle, points: 16}\n"
                           "time: {end: 10, step: 1.0e-8}\noutput: {every: 1.0e-4}\n")
    case_ = load_case(directory)
    assert case_.time.end / case_.time.step == pytest.approx(MAX_STEPS)
    assert case_.time.end / case_.cadence.every == pytest.approx(MAX_SNAPSHOTS)


@pytest.mark.parametrize(("text", "message"), [
    ("curve: {type: circle, radius: 1e300}\n" + TIME, "curve.radius = 1e+300: must be <= 1e+06"),
    ("curve: {type: circle}\ntime: {end: 1, step: 1.0e-300}\n", "time.step = 1e-300: below "),
    ("curve: {type: circle}\ntime: {end: 1}\noutput: {every: 1.0e-300}\n",
     "output.every = 1e-300: the run writes"),
])
def test_bad_bounds_exit_2_with_one_line(tmp_path, text, message):
    directory = write_case(tmp_path / "c", text)
    for command in (["check"], ["run", "--quiet"]):
        done = subprocess.run([str(FLOW), command[0], str(directory), *command[1:]],
                              capture_output=True, text=True, timeout=120, check=False)
        assert done.returncode == 2, done.stderr
        assert done.stderr.count("\n") == 1 and message in done.stderr, done.stderr
        assert not (directory / "output").exists()


# --------------------------------------------------------------------------- 8: study size


@pytest.fixture
def base(tmp_path) -> dict:
    (tmp_path / "case.yaml").write_text((ROOT / "cases" / "table2-5-eoc-affine" / "case.yaml")
                                        .read_text())
    return {"case": "case.yaml", "sweep": {"curve.points": [16, 32]},
            "measures": {"errors": {"t_M": 1.5}}}


def write_study(directory: Path, document: dict) -> Path:
    (directory / "study.yaml").write_text(yaml.safe_dump(document, sort_keys=False))
    return directory


SWEEPS = {
    "six-keys": ({f"tangential.{k}": list(range(1, 11)) for k in ("kappa1", "kappa2")}
                 | {f"velocity.{k}": [0.001 * i for i in range(1, 11)] for k in ("epsilon",)}
                 | {"curve.points": list(range(16, 26)), "time.end": list(range(1, 11)),
                    "time.lambda": list(range(1, 11))},
                 r"has 10 \(tangential.kappa1\) x 10 \(tangential.kappa2\) x 10 "
                 r"\(velocity.epsilon\) x 10 \(curve.points\) x 10 \(time.end\) x 10 "
                 r"\(time.lambda\) = 1000000 combinations"),
    "one-long-axis": ({"curve.points": list(range(16, 1017))},
                      r"has 1001 \(curve.points\) = 1001 combinations"),
}


@pytest.mark.parametrize("name", sorted(SWEEPS))
def test_studies_over_the_run_bound_are_refused_before_work(tmp_path, base, name):
    sweep, message = SWEEPS[name]
    base["sweep"] = sweep
    write_study(tmp_path, base)
    with peak_memory(30_000_000), pytest.raises(CaseError, match=r"study.yaml: sweep: " + message
                                                + r": at most 1000 runs in one study \(split "
                                                r"it, or sweep fewer values\)$"):
        study.run_study(str(tmp_path), workers=1)
    assert not (tmp_path / "output").exists()


def test_variants_count_as_an_axis_of_the_run_bound(tmp_path, base):
    base["sweep"] = {"curve.points": list(range(16, 117))}  # 101
    base["variants"] = {"values": {f"v{i}": {"tangential.kappa1": i} for i in range(10)}}
    write_study(tmp_path, base)
    with pytest.raises(CaseError, match=r"= 1010 combinations: at most 1000"):
        study.load_study(tmp_path)
    base["sweep"] = {"curve.points": list(range(16, 116))}  # 100 x 10: at the bound
    write_study(tmp_path, base)
    assert len(study.load_study(tmp_path).runs) == 1000


@pytest.mark.parametrize(("fmt", "message"), [
    (">1500000000", r"asks for cells 1500000000 characters wide: at most 40"),
    ("<41.3f", r"asks for cells 41 characters wide"),
    ("0100", r"asks for cells 100 characters wide"),
    ("x^99e", r"asks for cells 99 characters wide"),
    (".1000000f", r"asks for 1000000 digits: at most 20"),
    (".21e", r"asks for 21 digits"),
    ("{:.3f}", r"must be a Python format spec for numbers"),
    ("s", r"must be a Python format spec for numbers"),
    ("9" * 40, r"must be a Python format spec for numbers"),
    (7, r"must be a Python format spec for numbers"),
])
def test_table_formats_over_the_width_bound_are_refused(tmp_path, base, fmt, message):
    base["table"] = [{"layout": "grid", "rows": "curve.points", "measures": ["E_p1_q1"],
                      "format": fmt}]
    write_study(tmp_path, base)
    with peak_memory(30_000_000), pytest.raises(CaseError, match=r"study.yaml: table\[0\]"
                                                r".format = .*: " + message):
        study.load_study(tmp_path)


@pytest.mark.parametrize("fmt", [".7f", ">12.4e", "^40.20g", "+.3%", "_.2f"])
def test_table_formats_within_the_bounds_are_accepted(tmp_path, base, fmt):
    base["table"] = [{"layout": "grid", "rows": "curve.points", "measures": ["E_p1_q1"],
                      "format": fmt}]
    write_study(tmp_path, base)
    assert study.load_study(tmp_path).tables[0].format == fmt


def test_measure_sample_counts_are_bounded(tmp_path, base):
    base["measures"] = {"errors": {"t_M": 1.5, "M": 10**9}}
    write_study(tmp_path, base)
    with pytest.raises(CaseError, match=r"measures.errors.M = 1000000000: must be <= 100000$"):
        study.load_study(tmp_path)


class _BlockingCluster:
    """Stands in for distributed.LocalCluster: its start blocks until the test releases it."""

    release = threading.Event()
    started = threading.Event()
    finished = False

    def __init__(self, *args, **kwargs):
        type(self).started.set()
        type(self).release.wait(60)
        type(self).finished = True

    def close(self, timeout=None):
        pass


def test_a_stop_is_honoured_while_dask_starts(tmp_path, base, monkeypatch):
    import distributed

    monkeypatch.setattr(distributed, "LocalCluster", _BlockingCluster)
    write_study(tmp_path, base)
    try:
        code = study.run_study(str(tmp_path), workers=1, quiet=True,
                               should_stop=_BlockingCluster.started.is_set)
        assert not _BlockingCluster.finished  # it returned while Dask was still starting
    finally:
        _BlockingCluster.release.set()
    assert code == study.EXIT_STOPPED
    assert "0 of 2 runs done" in (tmp_path / "output" / "table.md").read_text()


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)],
                         ids=["SIGINT", "SIGTERM"])
def test_a_signalled_study_exits_with_the_signal_code(tmp_path, base, sig, code):
    base["sweep"] = {"curve.points": [96, 128]}  # runs of several seconds
    write_study(tmp_path, base)
    process = subprocess.Popen([str(FLOW), "study", str(tmp_path), "--workers", "1"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not (tmp_path / "output" / "study.json").exists():  # then Dask starts
            assert process.poll() is None and time.monotonic() < deadline
            time.sleep(0.01)
        time.sleep(0.2)
        process.send_signal(sig)
        out, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == code, err
    assert ": stopped" in out and "rerun to resume" in out
    assert "Traceback" not in err


# --------------------------------------------------------------------------- 9: --scheduler


@pytest.mark.parametrize(("address", "rule"), [
    ("not an address", r"$"),
    ("http://127.0.0.1:8786", r"; flow connects to tcp:// schedulers only \(not http://\)$"),
    ("tls://127.0.0.1:8786", r"; flow connects to tcp:// schedulers only \(not tls://\)$"),
    ("ucx://10.0.0.1:13337", r"; flow connects to tcp:// schedulers only \(not ucx://\)$"),
    ("tcp://127.0.0.1", r"$"),
    ("tcp://127.0.0.1:0", r"; the port must be a number in 1..65535$"),
    ("tcp://127.0.0.1:99999", r"; the port must be a number in 1..65535$"),
    ("tcp://127.0.0.1:port", r"; the port must be a number in 1..65535$"),
    ("tcp://:8786", r"; '' is not a host name or IP address$"),
    ("tcp://a_b:8786", r"; 'a_b' is not a host name or IP address$"),
    ("tcp://[zz::1]:8786", r"; \[zz::1\] is not an IPv6 address$"),
    ("tcp://host:1/path", r"$"),
    ("tcp://" + "a" * 400 + ":1", r"$"),
    ("tcp://h\x00:1", r"$"),
])
def test_bad_scheduler_addresses_are_refused_before_any_work(tmp_path, base, address, rule):
    write_study(tmp_path, base)
    with pytest.raises(CaseError, match=r"^flow study: --scheduler = '.*': must be "
                                        r"tcp://HOST:PORT \(e.g. tcp://127.0.0.1:8786\), the "
                                        r"address of a Dask scheduler" + rule) as info:
        study.run_study(str(tmp_path), scheduler=address)
    one_line(info.value)
    assert not (tmp_path / "output").exists()


@pytest.mark.parametrize(("address", "host", "port"), [
    ("tcp://127.0.0.1:8786", "127.0.0.1", 8786), ("127.0.0.1:1", "127.0.0.1", 1),
    ("tcp://[::1]:8786", "::1", 8786), ("tcp://scheduler-0.cluster.local:65535",
                                        "scheduler-0.cluster.local", 65535),
])
def test_good_scheduler_addresses_parse(address, host, port):
    assert study.parse_scheduler(address) == (host, port)


class _Server(socketserver.ThreadingTCPServer):
    daemon_threads = True
    allow_reuse_address = True


@contextlib.contextmanager
def fake_server(reply: bytes | None, close: bool = False):
    """A TCP server on 127.0.0.1 that sends ``reply`` (None: nothing) and then waits."""
    done = threading.Event()

    class Handler(socketserver.BaseRequestHandler):
        def handle(self):
            if reply:
                self.request.sendall(reply)
            if not close:
                done.wait(30)

    server = _Server(("127.0.0.1", 0), Handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield server.server_address[1]
    finally:
        done.set()
        server.shutdown()
        server.server_close()


def closed_port() -> int:
    with contextlib.closing(socket.socket()) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize(("reply", "close", "rule"), [
    (None, False, r"no Dask scheduler answered within 0.5 s"),
    (b"HTTP/1.1 403 Forbidden\r\nContent-Length: 0\r\n\r\n", False,
     r"answered, but not as a Dask scheduler \(it sent b'HTTP/1.1'\)"),
    (b"SSH-2.0-OpenSSH_9.2\r\n", False, r"answered, but not as a Dask scheduler \(it sent "
                                        r"b'SSH-2.0-'\)"),
    (struct.pack("Q", 64) + struct.pack("Q", 10**6) + b"\0" * 56, False,
     r"answered, but not as a Dask scheduler"),
    (struct.pack("Q", 64), True, r"cannot connect: the connection was closed"),
    (b"", True, r"cannot connect: the connection was closed"),
], ids=["silent", "http", "ssh", "bad-frame-count", "truncated", "closes-at-once"])
def test_servers_that_are_not_dask_are_refused_with_bounded_reads(reply, close, rule):
    with fake_server(reply, close) as port, peak_memory(5_000_000), pytest.raises(
            CaseError, match=rf"^flow study: --scheduler = 'tcp://127.0.0.1:{port}': "
            + rule) as info:
        study.probe_scheduler("127.0.0.1", port, timeout=0.5)
    one_line(info.value)


def test_a_closed_port_is_retried_until_the_deadline_then_refused():
    port = closed_port()
    with pytest.raises(CaseError, match=r"cannot connect: Connection refused \(for 0.3 s; is a "
                                        r"Dask scheduler running there\?\)$"):
        study.probe_scheduler("127.0.0.1", port, timeout=0.3)


def test_the_http_reproducer_through_flow_study(tmp_path, base):
    """The '3.07 EiB' of the issue: an HTTP answer read as a Dask frame length."""
    write_study(tmp_path, base)
    with fake_server(b"HTTP/1.1 400 Bad Request\r\n\r\n") as port:
        done = subprocess.run([str(FLOW), "study", str(tmp_path), "--scheduler",
                               f"tcp://127.0.0.1:{port}"], capture_output=True, text=True,
                              timeout=120, check=False)
    assert done.returncode == 2, done.stderr
    assert done.stderr == (f"flow: error: flow study: --scheduler = 'tcp://127.0.0.1:{port}': "
                           f"answered, but not as a Dask scheduler (it sent b'HTTP/1.1')\n")


def test_a_stop_is_honoured_while_connecting_to_a_silent_scheduler(tmp_path, base):
    write_study(tmp_path, base)
    with fake_server(None) as port:
        calls = []

        def should_stop() -> bool:
            calls.append(time.monotonic())
            return len(calls) > 5  # a few polls into the wait
        code = study.run_study(str(tmp_path), scheduler=f"tcp://127.0.0.1:{port}",
                               quiet=True, should_stop=should_stop)
    assert code == study.EXIT_STOPPED  # stopped, not timed out (a CaseError)


# --------------------------------------------------------------------------- docs


def test_the_limits_page_states_the_constants():
    """Each row of the documentation's Limits table shows the value of the constants it names."""
    import importlib
    import re

    section = (ROOT / "docs" / "guide" / "limits.md").read_text()
    rows = [line for line in section.splitlines() if line.startswith("| ") and "`flow." in line]
    assert len(rows) >= 15
    for row in rows:
        module = None
        for name in re.findall(r"`(flow\.\w+\.)?([A-Z_]+)`", row):
            prefix, constant = name
            if prefix:
                module = importlib.import_module(prefix.rstrip("."))
            value = getattr(module, constant)
            short = re.sub(r"e([+-])0*(\d)", lambda m: "e" + m[1].strip("+") + m[2],
                           f"{value:g}")
            shown = {str(value), f"{value:g}", short,
                     f"{value // (1 << 20)} MiB" if value >= 1 << 20 else str(value)}
            assert any(v in row for v in shown), (constant, value, row)


def dask_scheduler(port: int) -> subprocess.Popen:
    script = Path(sys.executable).parent / "dask"
    command = ([str(script), "scheduler"] if script.exists()
               else [sys.executable, "-m", "distributed.cli.dask_scheduler"])
    return subprocess.Popen([*command, "--host", "127.0.0.1", "--port", str(port),
                             "--no-dashboard"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)


@pytest.mark.parametrize("what", ["no-workers", "scheduler-dies"])
def test_waits_on_an_external_scheduler_have_deadlines(tmp_path, base, monkeypatch, what):
    write_study(tmp_path, base)
    port = closed_port()
    scheduler = dask_scheduler(port)
    try:
        if what == "no-workers":
            monkeypatch.setattr(study_execute, "STARTUP_TIMEOUT", 2.0)
            message = r"^flow study: no Dask worker joined within 2 s; completed runs are kept$"
        else:
            monkeypatch.setattr(study_execute, "LOST_TIMEOUT", 2.0)
            count = study_execute._worker_count

            def count_then_kill(*args):  # called in the run loop, once connected
                if scheduler.poll() is None:
                    scheduler.terminate()
                    scheduler.wait(30)
                return count(*args)
            monkeypatch.setattr(study_execute, "_worker_count", count_then_kill)
            message = (r"^flow study: lost the connection to the Dask scheduler( for 2 s)? "
                       r"\(client \w+\); completed runs are kept, rerun to resume$")
        with pytest.raises(FlowError, match=message):
            study.run_study(str(tmp_path), scheduler=f"tcp://127.0.0.1:{port}",
                            quiet=True)
    finally:
        scheduler.terminate()
        try:
            scheduler.wait(30)
        except subprocess.TimeoutExpired:
            scheduler.kill()
    assert "0 of 2 runs done" in (tmp_path / "output" / "table.md").read_text()


def _nested(function: str, levels: int, inner: str) -> str:
    for _ in range(levels):
        inner = f"{function}({inner})"
    return inner


@pytest.mark.parametrize(("key", "text"), [
    ("velocity.F", _nested("sign", 13, "x1")),
    ("velocity.F", _nested("sign", 28, "x1")),
    ("velocity.F", _nested("cbrt", 14, "x2")),
    ("velocity.F", _nested("sign", 7, _nested("cbrt", 7, "x1"))),
    ("velocity.w", _nested("sign", 14, "nu")),
], ids=["sign-13", "sign-28", "cbrt-14", "sign-cbrt", "w-sign"])
def test_expressions_that_grow_when_written_out_are_refused_before_compiling(
        tmp_path, monkeypatch, key, text):
    # sign and cbrt repeat their argument in the generated code: each level doubles the source.
    # Under 100 characters each, these would compile for minutes or exhaust memory.
    directory = write_case(tmp_path / "c", GOOD + "velocity: {law: expression, F: '0'}\n")
    monkeypatch.chdir(tmp_path)
    with pytest.raises(CaseError, match=rf"^--set: {key} = '.*': is too large when written out "
                       r"\(\d+ characters > 200000\): simplify it$") as info:
        load_case(directory, [f"{key}={text}"])
    one_line(info.value)
    small = _nested("sign", 4, "nu" if key == "velocity.w" else "x1")  # 8 times shorter
    assert load_case(directory, [f"{key}={small}"]).resolved["velocity"][key[9:]] == small
