"""`geff bench missions`: the protocol's plan and its arithmetic (full runs are the benchmark's job)."""

from __future__ import annotations

from executive.bench_missions import INDOOR_WORLDS, PART_TASKS, Trial, plan_trials, randomised_world, summarise
from executive.bench_missions import _rng_for


def test_the_default_plan_covers_table_one_and_the_qualitative_tasks() -> None:
    plan = plan_trials("default", trials=1, seed=0, procedural=1)
    groups = [group for group, *_ in plan]
    assert groups.count("object") == len(INDOOR_WORLDS)
    assert {g for g in groups if g.startswith("part:")} == {f"part:{t}" for t in PART_TASKS}
    assert {"scene_change", "lawn", "person", "procedural"} <= set(groups)


def test_the_plan_is_drawn_from_the_seed() -> None:
    def digest(seed: int) -> list:  # type: ignore[type-arg]
        return [(d, s.robot_start, tuple(o.at for o in s.objects)) for _, d, _, s in plan_trials("default", 1, seed, 0)]

    assert digest(4) == digest(4)
    assert digest(4) != digest(5)


def test_randomised_worlds_stay_valid_worlds_near_the_original() -> None:
    from sim.catalog import load_world

    for seed in range(5):
        spec = randomised_world("kitchen", _rng_for(seed, "t"))
        original = load_world("kitchen")
        assert abs(spec.robot_start[0] - original.robot_start[0]) <= 0.25
        assert len(spec.objects) == len(original.objects)


def test_rates_follow_the_papers_definitions() -> None:
    trials = [
        Trial("object", "kitchen", "a", 0, True, {"reached_target": True, "object_held": True}),
        Trial("object", "lab", "b", 1, False, {"reached_target": True, "object_held": False}, "4 grasp", "slipped"),
        Trial("part:mug-handle", "kitchen", "c", 2, False, {"reached_target": False, "object_held": False,
                                                            "part_held": False}, "2 navigate_to", "blocked"),
        Trial("part:cart-bar", "lab", "d", 3, True, {"reached_target": True, "object_held": True, "part_held": True}),
        Trial("lawn", "parking_lot", "e", 4, True, {"reached_target": True}, lawn_fraction=0.02),
        Trial("person", "lab", "f", 5, True, {"reached_target": True}, person_collisions=1),
    ]
    summary = summarise(trials)
    assert summary["nav_success"] == 0.75
    assert summary["object_success"] == 0.5 and summary["part_success"] == 0.5
    assert summary["overall_success"] == 0.5
    assert summary["part_success_by_task"] == {"mug-handle": 0.0, "cart-bar": 1.0}
    assert summary["lawn_path_fraction"] == 0.02 and summary["person_collisions"] == 1
    assert summary["scene_change_success"] is None
    assert sum(summary["failure_reasons"].values()) == 2
