"""Reading case and study files: YAML 1.2 within limits, and ``--set`` overrides.

Files and ``--set`` values are read as YAML 1.2 (core schema; :func:`parse_yaml`) within
the limits of a case file (:data:`MAX_CASE_BYTES`, :data:`flow.schema.MAX_NESTING`,
:data:`flow.schema.MAX_NODES`, :data:`MAX_NUMBER_DIGITS`), checked while the document is
composed; :func:`apply_overrides` sets dotted keys (``time.end=0.5``) in a copy of a document.
Errors are :func:`flow.schema.case_error` lines naming the file (or ``--set``) and the key.
"""

from __future__ import annotations

import copy
import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, ClassVar

import yaml

from flow.errors import CaseError
from flow.schema import (
    MAX_NESTING,
    MAX_NODES,
    case_error,
    check_structure,
    shown,
)

CASE_FILE = "case.yaml"

def case_file(path: str | Path) -> Path:
    """The case file of a case directory (or the file itself)."""
    path = Path(path)
    return path / CASE_FILE if path.is_dir() else path


#: Largest case or study file, and largest ``--set`` value (checked before reading).
MAX_CASE_BYTES = 256 * 1024
#: Most characters of a number written in YAML (Python refuses to convert 4300 digits).
MAX_NUMBER_DIGITS = 1000


class _Limit(Exception):
    """A YAML document over one of the limits, found while it is composed (before it is built)."""

    def __init__(self, rule: str) -> None:
        super().__init__(rule)
        self.rule = rule


# YAML 1.2 core schema (https://yaml.org/spec/1.2.2/#1023-core-schema): PyYAML implements
# YAML 1.1, where `1:30` is 90 (base 60), `010` is 8, `yes`/`no`/`on`/`off` are booleans and
# `2001-01-01` is a date. A case is read with the 1.2 rules: those are plain strings (and are
# then refused by the key's rule), `010` is 10, `0o17` is 15 and `0x1F` is 31.
_INT_RE = re.compile(r"[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+")
_FLOAT_RE = re.compile(r"[-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)([eE][-+]?[0-9]+)?"
                       r"|[-+]?\.(inf|Inf|INF)|\.(nan|NaN|NAN)")
_BOOL_RE = re.compile(r"true|True|TRUE|false|False|FALSE")
_NULL_RE = re.compile(r"~|null|Null|NULL|")


class _Loader(yaml.SafeLoader):
    """``yaml.SafeLoader`` with YAML 1.2 core-schema scalars, limits and no duplicate keys.

    The limits (:data:`MAX_NESTING`, :data:`MAX_NODES`, :data:`MAX_NUMBER_DIGITS`) are
    checked while the document is composed, so a document over them costs no more than the
    limit before it is refused. YAML would keep the last of two equal keys silently: refused.
    """

    yaml_implicit_resolvers: ClassVar[dict] = {}

    def __init__(self, stream) -> None:
        super().__init__(stream)
        self._depth = 0
        self._nodes = 0

    def compose_node(self, parent, index):
        collection = self.check_event(yaml.SequenceStartEvent, yaml.MappingStartEvent)
        if not self.check_event(yaml.AliasEvent):
            self._nodes += 1
            if self._nodes > MAX_NODES:
                raise _Limit(f"more than {MAX_NODES} values (the limit of a case file)")
        if collection:
            self._depth += 1
            if self._depth > MAX_NESTING:
                raise _Limit(f"values are nested more than {MAX_NESTING} levels deep")
        try:
            return super().compose_node(parent, index)
        finally:
            if collection:
                self._depth -= 1

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            self.flatten_mapping(node)
            seen: dict = {}
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.get(key)
                except TypeError:  # unhashable: SafeLoader reports it below
                    continue
                if first is not None:
                    mark = key_node.start_mark
                    raise _DuplicateKey(key, first, mark)
                seen[key] = key_node.start_mark
        return super().construct_mapping(node, deep=deep)

    def _number_text(self, node) -> str:
        text = self.construct_scalar(node)
        if len(text) > MAX_NUMBER_DIGITS:
            line = node.start_mark.line + 1
            raise _Limit(f"a number has too many digits ({len(text)} characters at line "
                         f"{line}; at most {MAX_NUMBER_DIGITS})")
        return text

    def construct_yaml12_int(self, node) -> int:
        text = self._number_text(node)
        if not _INT_RE.fullmatch(text):
            raise yaml.constructor.ConstructorError(
                None, None, f"{text!r} is not a YAML 1.2 integer", node.start_mark)
        if text.startswith("0o"):
            return int(text, 8)
        if text.startswith("0x"):
            return int(text, 16)
        return int(text)

    def construct_yaml12_float(self, node) -> float:
        text = self._number_text(node)
        if not _FLOAT_RE.fullmatch(text) and not _INT_RE.fullmatch(text):
            raise yaml.constructor.ConstructorError(
                None, None, f"{text!r} is not a YAML 1.2 float", node.start_mark)
        lower = text.lower()
        if lower.endswith(".inf"):
            return -math.inf if lower.startswith("-") else math.inf
        if lower == ".nan":
            return math.nan
        if lower.startswith(("0o", "0x")):
            return float(self.construct_yaml12_int(node))
        return float(text)

    def construct_yaml12_bool(self, node) -> bool:
        text = self.construct_scalar(node)
        if not _BOOL_RE.fullmatch(text):
            raise yaml.constructor.ConstructorError(
                None, None, f"{text!r} is not a YAML 1.2 boolean (true or false)",
                node.start_mark)
        return text.lower() == "true"


for _tag, _regex, _first in [
        ("tag:yaml.org,2002:bool", _BOOL_RE, "tTfF"),
        ("tag:yaml.org,2002:int", _INT_RE, "-+0123456789"),
        ("tag:yaml.org,2002:float", _FLOAT_RE, "-+0123456789."),
        ("tag:yaml.org,2002:null", _NULL_RE, ["~", "n", "N", ""])]:
    _Loader.add_implicit_resolver(_tag, re.compile(rf"^(?:{_regex.pattern})$"), list(_first))
_Loader.add_constructor("tag:yaml.org,2002:int", _Loader.construct_yaml12_int)
_Loader.add_constructor("tag:yaml.org,2002:float", _Loader.construct_yaml12_float)
_Loader.add_constructor("tag:yaml.org,2002:bool", _Loader.construct_yaml12_bool)


class _DuplicateKey(Exception):
    def __init__(self, key, first, mark) -> None:
        super().__init__(key)
        self.key, self.first, self.mark = key, first, mark


def read_text(file: Path, where: str, limit: int, what: str, key: str = "",
               value: Any = ...) -> str:
    """The UTF-8 text of ``file``, refused before it is read when larger than ``limit`` bytes."""
    data = read_bytes(file, where, limit, what, key, value)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise case_error(where, key, value, f"cannot be read: {err}") from None


def read_bytes(file: Path, where: str, limit: int, what: str, key: str = "",
                value: Any = ...) -> bytes:
    """The bytes of ``file``; its size is checked against ``limit`` before it is read."""
    try:
        size = file.stat().st_size
        if size > limit:
            raise case_error(where, key, value,
                             f"is {size} bytes: {what} has at most {limit} bytes")
        chunks, total = [], 0
        with file.open("rb") as stream:
            # In chunks: read(limit + 1) would allocate the whole limit at once; a file that
            # grows (or a FIFO) is still bounded.
            while total <= limit:
                chunk = stream.read(min(1 << 20, limit + 1 - total))
                if not chunk:
                    break
                chunks.append(chunk)
                total += len(chunk)
        data = b"".join(chunks)
    except OSError as err:
        raise case_error(where, key, value, f"cannot be read: {err}") from None
    if len(data) > limit:
        raise case_error(where, key, value, f"is larger than {limit} bytes: {what} has at most "
                         f"{limit} bytes")
    return data


def parse_yaml(text: str, where: str, key: str = "") -> Any:
    """``text`` read as YAML 1.2 (core schema) within the case-file limits.

    Parameters
    ----------
    text : str
        A YAML document (a case or study file, or the value of a ``--set``).
    where, key : str
        Named in the :class:`CaseError` of a problem (the file or ``--set``, and the key).

    Notes
    -----
    Limits: :data:`MAX_CASE_BYTES`, :data:`MAX_NESTING`, :data:`MAX_NODES`,
    :data:`MAX_NUMBER_DIGITS`; tags other than YAML's standard ones are refused
    (``yaml.SafeLoader``), duplicate keys are refused.
    """
    if len(text.encode("utf-8", "surrogatepass")) > MAX_CASE_BYTES:
        raise case_error(where, key, ..., f"is larger than {MAX_CASE_BYTES} bytes")
    try:
        document = yaml.load(text, Loader=_Loader)  # noqa: S506 - a SafeLoader subclass
    except _Limit as err:
        raise case_error(where, key, ..., err.rule) from None
    except _DuplicateKey as dup:
        raise case_error(where, key, ..., f"duplicate key {dup.key!r} at line {dup.mark.line + 1} "
                         f"(first at line {dup.first.line + 1}): give each key once") from None
    except yaml.MarkedYAMLError as err:
        mark = err.problem_mark
        at = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        raise case_error(where, key, ..., f"YAML syntax error at {at}{err.problem}") from None
    except yaml.YAMLError as err:
        raise case_error(where, key, ..., f"YAML error: {err}") from None
    except RecursionError:
        raise case_error(where, key, ..., f"values are nested too deeply (at most {MAX_NESTING} "
                         "levels)") from None
    except ValueError as err:  # e.g. an integer beyond Python's str-conversion limit
        rule = ("a number has too many digits" if "digits" in str(err)
                else f"YAML value error: {err}")
        raise case_error(where, key, ..., rule) from None
    check_structure(document, where, key)
    return document


def read_document(file: Path, where: str) -> Any:
    """The YAML document of ``file`` (:func:`parse_yaml`), with errors as :class:`CaseError`.

    The file's size is checked (:data:`MAX_CASE_BYTES`) before anything is read.
    """
    if not file.exists():
        if not file.parent.exists() or file.name != CASE_FILE:
            raise case_error(where, "", ..., "no such case directory or case file")
        raise case_error(where, "", ..., f"file not found: a case directory must hold {CASE_FILE}")
    if file.is_dir():
        raise case_error(where, "", ..., f"is a directory without {CASE_FILE}")
    text = read_text(file, where, MAX_CASE_BYTES, "a case or study file")
    return parse_yaml(text, where)


#: Most ``--set`` options of one command (each is also held to the case-file limits).
MAX_OVERRIDES = 1000
#: Most dotted parts of a ``--set`` key (a case key is ``section.key``).
MAX_KEY_PARTS = 4


def parse_override(text: str, where: str = "--set") -> tuple[str, Any]:
    """``'time.end=0.5'`` -> ``('time.end', 0.5)``; the value is read by :func:`parse_yaml`.

    The value is held to the limits of a case file (size, nesting, values, digits); an error
    names ``--set`` and the key, not the case file. A value that is not valid YAML (``[1``)
    is kept as the text (the key's rule then refuses it).
    """
    if not isinstance(text, str):
        raise case_error(where, "", ..., f"{shown(text)!r} must be KEY=VALUE text")
    if len(text) > MAX_CASE_BYTES:
        raise case_error(where, "", ..., f"an option of {len(text)} characters: at most "
                         f"{MAX_CASE_BYTES}")
    key, sep, value = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise case_error(where, "", ..., f"{shown(text)!r} must be KEY=VALUE, e.g. time.end=0.5")
    _check_key(key, where)
    if not value.strip():
        return key, None
    try:
        return key, parse_yaml(value, where, key)
    except CaseError as err:
        if err.rule.startswith("YAML syntax error"):
            return key, value
        raise


_KEY_RE = re.compile(r"[A-Za-z0-9_]+(?:\.[A-Za-z0-9_]+)*")


def _check_key(key: str, where: str) -> None:
    """A ``--set`` key is dotted words (letters, digits, ``_``), at most MAX_KEY_PARTS of them."""
    if not _KEY_RE.fullmatch(key) or key.count(".") >= MAX_KEY_PARTS:
        raise case_error(where, "", ..., f"key {shown(key)!r} must be a dotted case key like "
                         "time.end (words of letters, digits and _; at most "
                         f"{MAX_KEY_PARTS} parts)")


def apply_overrides(document: dict, overrides: Sequence[str] | Mapping[str, Any],
                    where: str = "--set") -> dict:
    """Set dotted keys (``{'time.end': 0.5}`` or ``['time.end=0.5']``) in a copy of ``document``.

    String overrides are read by :func:`parse_override`; mapping values are checked against
    the same structure limits (nesting, number of values) as a case file.
    """
    if len(overrides) > MAX_OVERRIDES:
        raise case_error(where, "", ..., f"{len(overrides)} overrides: at most {MAX_OVERRIDES}")
    document = copy.deepcopy(document)
    if isinstance(overrides, Mapping):
        items = []
        for key, value in overrides.items():
            if not isinstance(key, str):
                raise case_error(where, "", ..., f"key {shown(key)!r} must be a dotted case key")
            _check_key(key, where)
            check_structure(value, where, key)
            items.append((key, value))
    else:
        items = [parse_override(text, where) for text in overrides]
    for key, value in items:
        parts = key.split(".")
        node = document
        for depth, part in enumerate(parts[:-1]):
            child = node.get(part)
            if child is None:
                child = node[part] = {}
            if not isinstance(child, dict):
                raise case_error(where, ".".join(parts[: depth + 1]), child, "is not a section")
            node = child
        node[parts[-1]] = value
    check_structure(document, where)
    return document
