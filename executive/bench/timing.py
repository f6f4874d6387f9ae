"""The evaluation's timing figures, from its trials (however they were run: in process, `--jobs`, Ray)."""

from __future__ import annotations

import statistics
from typing import Any, Sequence


def timing_summary(trials: Sequence[Any]) -> dict[str, Any]:
    """`real_time_factor`: median over trials of simulated / wall seconds of the run (from the
    first tick); `startup_s`: median wall seconds from a trial's start (session, world,
    perception, tree) to its first tick. None without trials that ran."""
    ran = [t for t in trials if getattr(t, "wall_s", 0) > 0]
    factors = [t.elapsed_s / t.wall_s for t in ran]
    starts = [t.startup_s for t in ran if getattr(t, "startup_s", None)]
    return {
        "real_time_factor": round(statistics.median(factors), 3) if factors else None,
        "startup_s": round(statistics.median(starts), 2) if starts else None,
    }
