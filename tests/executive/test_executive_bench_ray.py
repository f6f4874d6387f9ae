"""`geff bench missions --ray`: trials as Ray tasks on a local instance give the in-process results."""

from __future__ import annotations

import dataclasses

import pytest

ray = pytest.importorskip("ray")

from executive.bench.missions import Trial, _safe_trial, perception_config, plan_trials  # noqa: E402
from executive.bench.ray_trials import run_trials  # noqa: E402
from executive.bench.timing import timing_summary  # noqa: E402

# Wall-clock fields differ between runs; everything else is the simulator's account.
_WALL = {"wall_s", "startup_s"}


def _jobs(max_time: float) -> list[tuple]:  # type: ignore[type-arg]
    plan = plan_trials("quick", trials=1, seed=0, procedural=0)[:2]
    return [
        (group, description, recipe, spec, i, perception_config("projection"), None, None, max_time)
        for i, (group, description, recipe, spec) in enumerate(plan)
    ]


def _outcome(trial: Trial) -> dict:  # type: ignore[type-arg]
    return {k: v for k, v in dataclasses.asdict(trial).items() if k not in _WALL}


@pytest.mark.slow
def test_two_trials_on_a_local_ray_instance_match_the_in_process_run() -> None:
    jobs = _jobs(max_time=2.0)
    remote = run_trials(jobs, _safe_trial, address=None, cpus=2)
    assert not ray.is_initialized()  # the instance started here is stopped again
    local = [_safe_trial(job, len(jobs), i) for i, job in enumerate(jobs)]
    assert [t.description for t in remote] == [j[1] for j in jobs]  # the plan's order
    assert [_outcome(t) for t in remote] == [_outcome(t) for t in local]
    assert all(t.elapsed_s > 0 and t.wall_s > 0 and t.startup_s > 0 for t in remote)
    timing = timing_summary(remote)
    assert timing["real_time_factor"] > 0 and timing["startup_s"] > 0


def test_timing_summary_takes_medians_and_skips_trials_that_never_ran() -> None:
    trials = [
        Trial("object", "lab", "a", 0, elapsed_s=10.0, wall_s=5.0, startup_s=2.0),
        Trial("object", "lab", "b", 1, elapsed_s=30.0, wall_s=5.0, startup_s=4.0),
        Trial("object", "lab", "c", 2, elapsed_s=20.0, wall_s=5.0, startup_s=3.0),
        Trial("object", "lab", "d", 3, reason="RuntimeError: broke before the first tick"),
    ]
    assert timing_summary(trials) == {"real_time_factor": 4.0, "startup_s": 3.0}
    assert timing_summary([]) == {"real_time_factor": None, "startup_s": None}
