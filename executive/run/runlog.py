"""The run log: JSON lines, one event per line, flushed as written.

Every line is a JSON object with `seq` (0, 1, ...), `t` (the run clock, s: simulated time in
simulation) and `event`, plus the event's fields. No wall-clock time is written, so a mission
run twice with one seed in simulation writes the same bytes; a crash leaves every line written
so far readable (each is flushed and ends in a newline).

Events: `run_start`, `status` (a tree node changed status), `skill_*` and `stop_motion` (from the
skills), `perception` (a call to the perception service), `plan` (a new base path or goal),
`driver_fault` (a fault appeared or cleared), `preempted`, `exception`, `safe_stop`,
`interrupt_ignored` (Ctrl-C pressed during the safe stop), `run_end`.

A run never destroys an earlier one: the log is written into a fresh hidden file beside `path`
and moved into place by `commit()` once the session has started. An earlier `run.jsonl` (and
its `report.json`) is then kept as `run.N.jsonl` (`report.N.json`), N the first free number.
A run that fails to start calls `discard()`: the folder is as it was.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import threading
from pathlib import Path
from typing import IO, Any, Callable, Mapping

import numpy as np


def _jsonable(value: Any) -> Any:
    """Numbers, arrays and odd objects into JSON (floats rounded to 1e-6: logs stay readable
    and identical across runs that agree to the micrometre)."""
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        f = float(value)
        if math.isnan(f) or math.isinf(f):
            return str(f)
        return round(f, 6)
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, set, frozenset)):
        return [_jsonable(v) for v in value]
    return repr(value)


class RunLog:
    """Append-only JSON-lines log on the run's clock. Callable as `log(event, fields)`."""

    def __init__(self, path: Path | None, now: Callable[[], float]) -> None:
        self.path = path  # where the log ends up (after `commit`)
        self._now = now
        self._file: IO[str] | None = None
        self._partial: Path | None = None  # where it is written until then
        if path is not None:
            fd, name = tempfile.mkstemp(prefix=f".{path.stem}-", suffix=".partial", dir=path.parent)
            self._partial = Path(name)
            os.fchmod(fd, 0o666 & ~_umask())  # mkstemp makes 0600; a log is as readable as open() makes it
            self._file = os.fdopen(fd, "w", encoding="utf-8")
        self._lock = threading.Lock()
        self.seq = 0
        self.events: list[dict[str, Any]] = []  # kept in memory for the report
        self.listeners: list[Callable[[dict[str, Any]], None]] = []

    def __call__(self, event: str, fields: Mapping[str, Any] | None = None) -> None:
        self.write(event, **dict(fields or {}))

    def write(self, event: str, **fields: Any) -> dict[str, Any]:
        with self._lock:
            record: dict[str, Any] = {"seq": self.seq, "t": _jsonable(fields.pop("t", self._now())), "event": event}
            record.update({k: _jsonable(v) for k, v in fields.items()})
            self.seq += 1
            self.events.append(record)
            if self._file is not None:
                self._file.write(json.dumps(record, sort_keys=False) + "\n")
                self._file.flush()
        for listener in self.listeners:
            listener(record)
        return record

    def commit(self) -> None:
        """Move the log into place (the session has started), keeping an earlier run's log and
        report under the first free `run.N.jsonl` / `report.N.json`. Idempotent."""
        with self._lock:
            if self._partial is None or self.path is None:
                return
            if self.path.exists():
                _keep_earlier_run(self.path)
            os.replace(self._partial, self.path)
            self._partial = None

    def discard(self) -> None:
        """Close and delete a log that was never committed (the run did not start)."""
        self.close()
        if self._partial is not None:
            self._partial.unlink(missing_ok=True)
            self._partial = None

    def close(self) -> None:
        with self._lock:
            if self._file is not None:
                self._file.close()
                self._file = None


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _keep_earlier_run(log_path: Path) -> None:
    """Rename `run.jsonl` (and `report.json` beside it) to the first free `run.N.jsonl`."""
    folder, stem = log_path.parent, log_path.stem
    n = 1
    while (folder / f"{stem}.{n}.jsonl").exists() or (folder / f"report.{n}.json").exists():
        n += 1
    os.replace(log_path, folder / f"{stem}.{n}.jsonl")
    report = folder / "report.json"
    if report.exists():
        os.replace(report, folder / f"report.{n}.json")


def read_log(path: Path) -> list[dict[str, Any]]:
    """Every complete line of a run log (a torn last line, from a crash mid-write, is skipped)."""
    events = []
    with open(path, encoding="utf-8") as f:
        for line in f:
            if not line.endswith("\n"):
                break
            events.append(json.loads(line))
    return events
