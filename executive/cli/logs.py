"""Terminal output through stdlib `logging`: `-v` more, `-q` less, third-party bars off.

    configure(verbosity)   # -q: -1, default: 0, -v: 1, -vv: 2

geff's own loggers (`geff.*` and the project's packages) write to stderr: progress and
phase lines at INFO (shown by default, as the bare message), details at DEBUG (`-v`).
`-q` keeps warnings and errors only. Third-party libraries stay at WARNING (ERROR under `-q`).
Progress bars of libraries (tqdm in transformers/huggingface_hub/sentence-transformers, e.g.
"Loading weights") are switched off: geff draws its own progress, and a bar in a log file is
noise. They are off through the libraries' own switches (environment variables read at import,
and transformers' `disable_progress_bar` when it is already imported).
"""

from __future__ import annotations

import logging
import os
import sys

#: Top-level packages whose loggers follow -v/-q (the project's own code).
OWN_PACKAGES = ("geff", "executive", "skills", "perception", "motion", "drivers", "sim")


def level_for(verbosity: int) -> int:
    """The level of geff's own loggers for a verbosity (-1 quiet, 0 default, 1+ verbose)."""
    if verbosity < 0:
        return logging.WARNING
    if verbosity == 0:
        return logging.INFO
    return logging.DEBUG


def quiet_third_party_bars() -> None:
    """Switch off library progress bars (tqdm) for this process and its children."""
    os.environ["HF_HUB_DISABLE_PROGRESS_BARS"] = "1"
    os.environ["TQDM_DISABLE"] = "1"
    transformers_logging = sys.modules.get("transformers.utils.logging")
    if transformers_logging is not None:
        transformers_logging.disable_progress_bar()
    hub = sys.modules.get("huggingface_hub.utils")
    if hub is not None and hasattr(hub, "disable_progress_bars"):
        hub.disable_progress_bars()


class _Format(logging.Formatter):
    """INFO as the bare message (progress lines); other levels prefixed with theirs."""

    def format(self, record: logging.LogRecord) -> str:
        text = super().format(record)
        if record.levelno == logging.INFO:
            return text
        return f"{record.levelname.lower()}: {record.name}: {text}"


class _StderrHandler(logging.StreamHandler):  # type: ignore[type-arg]
    """Writes to whatever `sys.stderr` is at emit time (tests and redirections replace it)."""

    def emit(self, record: logging.LogRecord) -> None:
        self.stream = sys.stderr
        super().emit(record)


def configure(verbosity: int = 0) -> None:
    """Set up logging for one `geff` invocation (idempotent: replaces its own handler)."""
    quiet_third_party_bars()
    if verbosity < 0:
        os.environ.setdefault("TRANSFORMERS_VERBOSITY", "error")
    handler = _StderrHandler()
    handler.setFormatter(_Format("%(message)s"))
    handler.set_name("geff")
    root = logging.getLogger()
    for old in [h for h in root.handlers if h.get_name() == "geff"]:
        root.removeHandler(old)
    root.addHandler(handler)
    root.setLevel(logging.ERROR if verbosity < 0 else logging.WARNING)
    for name in OWN_PACKAGES:
        logging.getLogger(name).setLevel(level_for(verbosity))
