"""Error types of `flow`.

Every error a user can cause derives from :class:`FlowError`; the CLI turns
these into one line on stderr (no traceback unless ``--debug``).
"""

from __future__ import annotations


class FlowError(Exception):
    """Base class of every error raised on purpose by `flow`."""


class ExpressionError(FlowError, ValueError):
    """An expression that does not parse, uses an unknown name, or is not plain arithmetic."""


class GeometryError(FlowError, ValueError):
    """An input polygon that the scheme cannot start from (coincident vertices, self-intersection, ...)."""


class CaseError(FlowError, ValueError):
    """A case or study file that is wrong: says the file, the key path, the value and the rule.

    Parameters
    ----------
    file : str
        The file the value came from (``cases/x/case.yaml``), or ``""``.
    key : str
        Dotted key path (``velocity.gamma``), or ``""`` for the whole document.
    value : object
        The offending value (rendered with ``repr``); ``...`` when there is none to show.
    rule : str
        What was expected (``must be a number``).
    """

    def __init__(self, file: str, key: str, value: object, rule: str) -> None:
        self.file = file
        self.key = key
        self.value = value
        self.rule = rule
        super().__init__(self._format())

    def _format(self) -> str:
        where = f"{self.file}: " if self.file else ""
        if self.key and self.value is not ...:
            return f"{where}{self.key} = {self.value!r}: {self.rule}"
        if self.key:
            return f"{where}{self.key}: {self.rule}"
        return f"{where}{self.rule}"

