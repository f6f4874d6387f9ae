"""A mission file's problems, each with where it is: `file:line: field: message`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Sequence


@dataclass(frozen=True)
class MissionIssue:
    """One problem in a mission file. `line` is 1-based; `field` a dotted path ('' for the file)."""

    source: str
    line: int
    field: str
    message: str

    def __str__(self) -> str:
        where = f"{self.source}:{self.line}"
        return f"{where}: {self.field}: {self.message}" if self.field else f"{where}: {self.message}"


class MissionError(ValueError):
    """A mission file failed validation; `issues` holds every problem found."""

    def __init__(self, issues: Sequence[MissionIssue]) -> None:
        self.issues = list(issues)
        super().__init__("\n".join(str(i) for i in self.issues))


def format_field(loc: Iterable[str | int]) -> str:
    """('steps', 2, 'navigate_to', 'target') -> 'steps[2].navigate_to.target'."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += f".{part}" if out else str(part)
    return out
