"""Sphinx directives of the flow documentation that read the code (no copies in the docs).

``{flow-case-reference}``
    The case-file reference generated from :data:`flow.schema.SCHEMA`
    (:func:`flow.reference.case_reference_markdown`), so the documented keys, defaults and
    rules are the ones the loader applies.
``{flow-law-table}``
    The normal velocity laws of the registry :data:`flow.laws.LAWS`: each name, the first
    line of its builder's docstring, and the ``velocity`` keys that apply to it (from the
    schema), so a new law appears with nothing to edit here.

``{flow-run-messages}``
    How a run can end: every reason of :data:`flow.solver.MESSAGES` with its status and its
    message template.
``{flow-cli-help} [COMMAND]``
    The ``--help`` text of ``flow`` or of ``flow COMMAND``, run at build time
    (``python -m flow COMMAND --help``, 100 columns), as a literal block.
``flow-docstring`` (reST, inside ``{eval-rst}``), argument a path from the repository root
    The module docstring of a Python file that is not imported (a ``postprocess/`` script,
    the ParaView plugin, which runs only in ParaView's Python), read with :mod:`ast`.
``flow-postprocess-scripts`` (reST, inside ``{eval-rst}``)
    A section per script of ``postprocess/`` (every ``*.py`` not starting with ``_``): its
    module docstring, so a new script appears with nothing to edit here.

The first two produce Markdown and parse it into the page (the pages are MyST); the last two
parse reST, the docstrings' markup.
"""

from __future__ import annotations

import ast
import inspect
import os
import subprocess
import sys
from pathlib import Path

from docutils import nodes
from docutils.statemachine import StringList
from sphinx.util.docutils import SphinxDirective
from sphinx.util.nodes import nested_parse_with_titles

ROOT = Path(__file__).resolve().parents[2]


class _MarkdownDirective(SphinxDirective):
    """A directive whose output is Markdown text made by :meth:`markdown`."""

    has_content = False
    source = "flow"

    def markdown(self) -> str:
        raise NotImplementedError

    def run(self) -> list[nodes.Node]:
        container = nodes.container()
        lines = StringList(self.markdown().splitlines(), source=self.source)
        self.state.nested_parse(lines, self.content_offset, container)
        return container.children


class CaseReference(_MarkdownDirective):
    """The generated case reference."""

    source = "flow.reference"

    def markdown(self) -> str:
        from flow.reference import BEGIN, END, case_reference_markdown

        lines = case_reference_markdown().splitlines()
        return "\n".join(line for line in lines if line not in (BEGIN, END))


def _cell(text: str) -> str:
    return " ".join(text.split()).replace("|", "\\|")


class LawTable(_MarkdownDirective):
    """The law registry as a table: name, what it is, the keys that apply."""

    source = "flow.laws"

    def markdown(self) -> str:
        from flow.case import SCHEMA
        from flow.laws import LAWS

        keys = SCHEMA["velocity"]
        lines = ["| `velocity.law` | beta | keys |", "|---|---|---|"]
        for name, builder in LAWS.items():
            summary = (inspect.getdoc(builder) or "").split("\n\n")[0]
            applying = [f"`{key}`" for key, spec in keys.items()
                        if spec.applies is not None and spec.applies[0] == "law"
                        and name in spec.applies[1]]
            lines.append(f"| `{name}` | {_cell(summary)} | {', '.join(applying)} |")
        return "\n".join(lines)


class RunMessages(_MarkdownDirective):
    """The table of reasons a run ends for, from :data:`flow.solver.MESSAGES`."""

    source = "flow.solver"

    def markdown(self) -> str:
        from flow.solver import MESSAGES

        lines = ["| reason | status | message |", "|---|---|---|"]
        for reason, (status, template) in MESSAGES.items():
            lines.append(f"| `{reason}` | `{status}` | {_cell(template)} |")
        return "\n".join(lines)


class CliHelp(SphinxDirective):
    """``flow [COMMAND] --help`` as printed, so the reference is the parser's own text."""

    optional_arguments = 1

    def run(self) -> list[nodes.Node]:
        command = [sys.executable, "-m", "flow", *self.arguments, "--help"]
        env = {**os.environ, "COLUMNS": "100",
               "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
        done = subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True,
                              timeout=120)
        if done.returncode != 0:
            raise self.error(f"{' '.join(command[1:])} exited {done.returncode}: "
                             f"{done.stderr.strip()[-500:]}")
        text = done.stdout.rstrip()
        block = nodes.literal_block(text, text)
        block["language"] = "text"
        return [block]


def module_docstring(path: Path) -> str:
    """The module docstring of the Python file at ``path`` (empty if it has none)."""
    return ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))) or ""


class _RstDirective(SphinxDirective):
    """A directive whose output is reST text (with section titles) made by :meth:`rst`."""

    def rst(self) -> str:
        raise NotImplementedError

    def run(self) -> list[nodes.Node]:
        container = nodes.container()
        lines = StringList(self.rst().splitlines(), source=self.source)
        nested_parse_with_titles(self.state, lines, container)
        return container.children


class Docstring(_RstDirective):
    """The module docstring of one file of the repository."""

    required_arguments = 1

    def rst(self) -> str:
        path = ROOT / self.arguments[0]
        self.env.note_dependency(str(path))
        self.source = str(path)
        return module_docstring(path)


class PostprocessScripts(_RstDirective):
    """A section per ``postprocess/`` script with its module docstring."""

    def rst(self) -> str:
        parts = []
        for path in sorted((ROOT / "postprocess").glob("*.py")):
            if path.name.startswith("_"):
                continue
            self.env.note_dependency(str(path))
            title = f"``{path.name}``"
            parts += [title, "~" * len(title), "", module_docstring(path), ""]
        self.source = str(ROOT / "postprocess")
        return "\n".join(parts)


def setup(app):
    app.add_directive("flow-case-reference", CaseReference)
    app.add_directive("flow-law-table", LawTable)
    app.add_directive("flow-run-messages", RunMessages)
    app.add_directive("flow-cli-help", CliHelp)
    app.add_directive("flow-docstring", Docstring)
    app.add_directive("flow-postprocess-scripts", PostprocessScripts)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
