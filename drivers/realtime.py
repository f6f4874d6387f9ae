"""Real-time scheduling for a driver's control thread: Linux `SCHED_FIFO`, where permitted.

A 500 Hz loop on an ordinary (CFS) thread shares the CPU with everything else on the computer:
under load its wake-ups are late by milliseconds (docs/drivers.md has the figures). Under
`SCHED_FIFO` the loop's thread runs as soon as its sleep ends, ahead of every ordinary thread.
It needs root or CAP_SYS_NICE (or an `rtprio` limit); without them the loop runs as before and
says why. The policy is per thread: only the control loop's thread is raised.
"""

from __future__ import annotations

import os

#: SCHED_FIFO priorities Linux accepts for a thread (1 lowest, 99 highest).
PRIORITY_RANGE = (1, 99)


def request_realtime(priority: int) -> str | None:
    """Put the calling thread under SCHED_FIFO at `priority`. None if it now runs so, else why
    not (the platform has no SCHED_FIFO, or the process may not raise its threads)."""
    lo, hi = PRIORITY_RANGE
    if not lo <= int(priority) <= hi:
        raise ValueError(f"realtime priority {priority}: must be in [{lo}, {hi}]")
    if not hasattr(os, "sched_setscheduler"):
        return "SCHED_FIFO is not available on this platform"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(priority)))
    except PermissionError:
        return "not permitted (needs root, CAP_SYS_NICE or an rtprio limit)"
    except OSError as exc:
        return f"refused: {exc}"
    return None
