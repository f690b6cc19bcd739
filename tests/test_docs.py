"""The documentation builds from a clean copy with the README's command, and is complete.

One build (a few minutes: it runs every case of ``cases/``, reduced, to draw the gallery)
of a copy of the repository without any generated file, with the ``sphinx-build`` options
the README gives (``-W``: a warning fails the build). Then the built HTML is checked: a
gallery page for every case directory with its picture (an ``<img>`` whose file exists and
is a non-blank PNG), every key of the schema in the case reference, the public API, and
nothing loaded from the network.
"""

from __future__ import annotations

import re
import shlex
import shutil
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
CASES = sorted(p.parent.name for p in (ROOT / "cases").glob("*/case.yaml"))

# What a fresh clone does not have: generated docs, runs, caches, environments.
_IGNORED = {".git", ".venv", "venv", "__pycache__", ".pytest_cache", ".hypothesis",
            ".ruff_cache"}


def ignore(directory: str, names: list[str]) -> set[str]:
    """``shutil.copytree``'s ``ignore``: the files of :data:`_IGNORED`, run outputs
    (directories ``output*``), the generated docs (``docs/_build``, ``docs/gallery``)."""
    here = Path(directory)
    out = set()
    for name in names:
        path = here / name
        if name in _IGNORED or name.endswith(".egg-info") or name.endswith((".vtp", ".pvd")):
            out.add(name)
        elif path.is_dir() and (name.startswith("output")
                                or (here == ROOT / "docs" and name in ("_build", "gallery"))):
            out.add(name)
    return out


def docs_command() -> list[str]:
    """The ``sphinx-build`` arguments of the README's docs command (after ``sphinx-build``)."""
    blocks = re.findall(r"^```[a-z]*\n(.*?)^```", README, flags=re.S | re.M)
    command = next(b.strip() for b in blocks if "sphinx-build" in b)
    words = shlex.split(command.split("sphinx-build", 1)[1])
    return words


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> Path:
    """The HTML output of a clean build of a copy of the repository."""
    copy = tmp_path_factory.mktemp("clone") / "flow"
    shutil.copytree(ROOT, copy, ignore=ignore)
    arguments = docs_command()
    done = subprocess.run([sys.executable, "-m", "sphinx", *arguments], cwd=copy,
                          capture_output=True, text=True, timeout=1800)
    assert done.returncode == 0, (f"sphinx-build {' '.join(arguments)} failed:\n"
                                  f"{done.stderr[-6000:]}\n{done.stdout[-3000:]}")
    assert "WARNING" not in done.stderr, done.stderr[-6000:]
    html = copy / arguments[-1]
    assert (html / "index.html").is_file()
    return html


class _Tags(HTMLParser):
    """The ``(tag, attributes)`` of every start tag of a page."""

    def __init__(self) -> None:
        super().__init__()
        self.tags: list[tuple[str, dict[str, str]]] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, {k: v or "" for k, v in attrs}))


def tags(page: Path) -> list[tuple[str, dict[str, str]]]:
    parser = _Tags()
    parser.feed(page.read_text(encoding="utf-8"))
    return parser.tags


def picture_check(path: Path) -> tuple[int, int]:
    """The size of the PNG at ``path``; fails if it is not a PNG or is one colour."""
    from PIL import Image

    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    with Image.open(path) as image:
        pixels = np.asarray(image.convert("RGB"), dtype=float)
    assert pixels.reshape(-1, 3).std(axis=0).max() > 5, f"{path} is blank"
    return pixels.shape[1], pixels.shape[0]


def test_the_readme_command_builds_with_warnings_as_errors():
    arguments = docs_command()
    assert "-W" in arguments and arguments[-2:] == ["docs", "docs/_build/html"]


def test_there_are_cases():
    assert len(CASES) >= 30 and "fig4a-curvature-left" in CASES


@pytest.mark.parametrize("case", CASES)
def test_every_case_has_a_page_with_its_picture(built, case):
    page = built / "gallery" / f"{case}.html"
    assert page.is_file(), f"no gallery page for cases/{case}"
    images = [a["src"] for tag, a in tags(page) if tag == "img"]
    pictures = [src for src in images if Path(src).stem.startswith(case)]
    assert pictures, f"{page.name} has no picture of {case} (images: {images})"
    width, height = picture_check((page.parent / pictures[0]).resolve())
    assert width >= 800 and height >= 500
    text = page.read_text(encoding="utf-8")
    # Its case.yaml, verbatim (its first key line), and how the picture was made.
    first_key = next(line for line in (ROOT / "cases" / case / "case.yaml").read_text()
                     .splitlines() if line and not line.startswith(("#", " ")))
    assert first_key.split(":")[0] in text
    assert "How the picture was made" in text


def test_the_gallery_index_shows_every_case(built):
    index = built / "gallery" / "index.html"
    links = {Path(a["href"].split("#")[0]).stem for tag, a in tags(index)
             if tag == "a" and a.get("href", "").endswith(".html")}
    assert set(CASES) <= links
    thumbs = [a["src"] for tag, a in tags(index) if tag == "img"]
    assert len(thumbs) == len(CASES)
    for src in thumbs:
        picture_check((index.parent / src).resolve())


def test_the_case_reference_holds_every_key_of_the_schema(built):
    from flow.case import SCHEMA

    text = (built / "guide" / "case-file.html").read_text(encoding="utf-8")
    for section, keys in SCHEMA.items():
        for key in keys:
            assert f'<span class="pre">{key}</span>' in text, f"{section}.{key} is missing"


def test_the_api_reference_documents_the_public_api(built):
    text = (built / "api.html").read_text(encoding="utf-8")
    for name in ("flow.runner.run_case", "flow.build.load_case", "flow.schema.SCHEMA",
                 "flow.schema.case_error", "flow.study_spec.load_study", "flow.solver.evolve",
                 "flow.solver.TimeControl", "flow.state.State", "flow.stepper.Stepper",
                 "flow.io.read_series", "flow.io.read_history",
                 "flow.laws.make_law", "flow.tangential.shape_function",
                 "flow.errors.CaseError"):
        assert f'id="{name}"' in text, f"{name} is not documented"


def test_no_page_loads_anything_from_the_network(built):
    remote = re.compile(r"^(https?:)?//")
    for page in built.rglob("*.html"):
        for tag, attributes in tags(page):
            if tag in ("img", "script", "iframe", "source", "video", "audio"):
                assert not remote.match(attributes.get("src", "")), (page, tag, attributes)
            if tag == "link" and attributes.get("rel") in ("stylesheet", "preload", "icon"):
                assert not remote.match(attributes.get("href", "")), (page, tag, attributes)
    assert (built / "_static" / "mathjax" / "tex-chtml.js").is_file()


def test_the_repository_is_self_contained():
    """No file points to reading notes outside the repository."""
    # Not spelled out: this file is read too.
    needle, outside = "NOTES" + ".md", "/work/" + "shared"
    offenders = [str(p.relative_to(ROOT)) for folder in ("flow", "cases", "tests", "docs",
                                                           "postprocess", "bench")
                 for p in (ROOT / folder).rglob("*") if p.is_file()
                 and "gallery" not in p.parts and "_build" not in p.parts
                 and p.suffix in (".py", ".md", ".yaml", ".txt", ".c")
                 and any(text in p.read_text(encoding="utf-8", errors="replace")
                         for text in (needle, outside))]
    offenders += ["README.md"] if needle in README else []
    assert not offenders


def python_blocks(page: Path) -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", page.read_text(), flags=re.S | re.M)


@pytest.mark.parametrize("page", ["quickstart.md", "guide/laws.md", "guide/output.md"])
def test_python_examples_of_the_docs_run(page, tmp_path, monkeypatch):
    """Every ```python block of the page runs (in a copy of the cases it names)."""
    import os

    if "VTK_DEFAULT_OPENGL_WINDOW" not in os.environ:  # off-screen pyvista without a display
        monkeypatch.setenv("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    blocks = python_blocks(ROOT / "docs" / page)
    assert blocks
    for case in set(re.findall(r"cases/[\w.-]+", "".join(blocks))):
        shutil.copytree(ROOT / case, tmp_path / case, ignore=shutil.ignore_patterns("output*"))
    monkeypatch.chdir(tmp_path)
    if page == "guide/output.md":  # reads a run's output: make one, short
        import flow

        flow.run_case("cases/fig4a-curvature-left", overrides={"time.end": 0.01}, force=True)
    for block in blocks:
        exec(compile(block, page, "exec"), {"__name__": "__docs__"})
