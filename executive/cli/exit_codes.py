"""The exit statuses of `geff` (one meaning each, so scripts can tell failures apart).

0   success
1   the mission ran and failed (or timed out, or raised)
2   invalid input: a mission, task text, world file or command-line argument (argparse's own 2)
3   cannot start: the world, the robot or the perception service could not be opened
130 interrupted (Ctrl-C), the shell's 128 + SIGINT
"""

from __future__ import annotations

from enum import IntEnum


class Exit(IntEnum):
    """`geff`'s exit statuses; see the module docstring."""

    SUCCESS = 0
    MISSION_FAILED = 1
    INVALID_INPUT = 2
    CANNOT_START = 3
    INTERRUPTED = 130


def for_outcome(outcome: str) -> Exit:
    """The exit status of a finished run from its `RunResult.outcome`."""
    if outcome == "success":
        return Exit.SUCCESS
    if outcome == "preempted":
        return Exit.INTERRUPTED
    return Exit.MISSION_FAILED
