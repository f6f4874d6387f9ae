"""`geff bench missions`: the protocol's plan and its arithmetic (full runs are the benchmark's job)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from executive.bench.missions import (
    INDOOR_WORLDS,
    PART_TASKS,
    Trial,
    _rng_for,
    plan_trials,
    randomised_world,
    summarise,
)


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
        Trial(
            "part:mug-handle",
            "kitchen",
            "c",
            2,
            False,
            {"reached_target": False, "object_held": False, "part_held": False},
            "2 navigate_to",
            "blocked",
        ),
        Trial("part:cart-bar", "lab", "d", 3, True, {"reached_target": True, "object_held": True, "part_held": True}),
        Trial("lawn", "parking_lot", "e", 4, True, {"reached_target": True}, lawn_fraction=0.02),
        Trial(
            "person",
            "lab",
            "f",
            5,
            True,
            {"reached_target": True},
            person_collisions=1,
            closest_person_m=0.9,
            replans=7,
        ),
    ]
    summary = summarise(trials)
    assert summary["nav_success"] == 0.75
    assert summary["object_success"] == 0.5 and summary["part_success"] == 0.5
    assert summary["overall_success"] == 0.5
    assert summary["part_success_by_task"] == {"mug-handle": 0.0, "cart-bar": 1.0}
    assert summary["lawn_path_fraction"] == 0.02 and summary["person_collisions"] == 1
    assert summary["person_closest_m"] == 0.9 and summary["person_replans"] == 7
    assert summary["scene_change_success"] is None
    assert sum(summary["failure_reasons"].values()) == 2


# --- the auxiliary-input ablation (Table II) --------------------------------------------------

import json  # noqa: E402
from pathlib import Path  # noqa: E402

import pytest  # noqa: E402

import executive.bench.missions as bench  # noqa: E402
from executive.bench.missions import ABLATION_GROUP, summarise_ablation  # noqa: E402


def _argument_error(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    with pytest.raises(SystemExit) as exit_info:
        bench.main(argv)
    assert exit_info.value.code == 2
    return capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--ablation", "--backend", "projection"], "cannot run with --backend projection"),
        (
            ["--ablation", "--suite", "default", "--checkpoint", "nowhere.pt"],
            "--checkpoint: nowhere.pt: no such checkpoint file",
        ),
        (["--ablation", "--no-aux-checkpoint", "perception/geff/data/geff_small.pt"], "trained with the aux input"),
        (["--ablation", "--checkpoint", "perception/geff/data/geff_small_noaux.pt"], "trained without the aux input"),
        (["--checkpoint", "perception/geff/data/geff_small.pt"], "--checkpoint is for the geff backend"),
        (
            ["--backend", "geff", "--no-aux-checkpoint", "perception/geff/data/geff_small_noaux.pt"],
            "--no-aux-checkpoint is only used by --ablation",
        ),
        (["--trials", "0"], "--trials must be >= 1"),
        (["--jobs", "0"], "--jobs must be >= 1"),
    ],
)
def test_bad_arguments_are_refused_with_a_message_before_any_trial(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, argv: list[str], message: str
) -> None:
    monkeypatch.setattr(bench, "run_trial", lambda *a: pytest.fail("a trial ran despite bad arguments"))
    assert message in _argument_error(capsys, argv)


def test_a_suite_without_the_table_two_worlds_cannot_ablate(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(
        bench.SUITES, "lab_only", {"object": ("lab",), "part": (), "scene_change": 0, "lawn": 0, "person": 0}
    )
    assert "suite 'lab_only' has none" in _argument_error(capsys, ["--ablation", "--suite", "lab_only"])


def test_ablation_rates_pair_the_aux_object_trials_with_the_no_aux_reruns() -> None:
    trials = [
        Trial("object", "kitchen", "a", 0, True, {"reached_target": True, "object_held": True}),
        Trial("object", "meeting_room", "b", 1, False, {"reached_target": True, "object_held": False}),
        Trial("object", "lab", "c", 2, True, {"reached_target": True, "object_held": True}),  # not a Table II world
        Trial(ABLATION_GROUP, "kitchen", "a [no aux]", 0, False, {"reached_target": False, "object_held": False}),
        Trial(ABLATION_GROUP, "meeting_room", "b [no aux]", 1, False, {"reached_target": True, "object_held": False}),
    ]
    assert summarise_ablation(trials) == {
        "aux": {"nav_success": 1.0, "object_success": 0.5, "n": 2},
        "no_aux": {"nav_success": 0.5, "object_success": 0.0, "n": 2},
    }


def test_ablation_runs_each_table_two_trial_with_both_checkpoints_and_reports_them(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """The wiring of `--ablation`, with the missions replaced by a fake (full runs are the benchmark's)."""
    ran: list[tuple[str, str, int, dict]] = []  # type: ignore[type-arg]

    def fake_trial(group, description, recipe, spec, seed, perception, image_size, report_dir, max_time):  # type: ignore[no-untyped-def]
        ran.append((group, recipe[1], seed, perception))
        aux = not perception["geff"]["checkpoint"].endswith("noaux.pt")
        return Trial(group, recipe[1], description, seed, aux, {"reached_target": True, "object_held": aux})

    monkeypatch.setattr(bench, "run_trial", fake_trial)
    monkeypatch.setattr(bench, "frame_to_answer", lambda perception, size: 0.5)
    out = tmp_path / "r.json"
    summary = bench.main(["--ablation", "--trials", "2", "--out", str(out)])

    assert summary["backend"] == "geff" and summary["suite"] == "table2"
    assert {world for _, world, _, _ in ran} == {"meeting_room", "kitchen"} and len(ran) == 8
    by_model = {g: sorted((w, s) for gg, w, s, _ in ran if gg == g) for g in ("object", ABLATION_GROUP)}
    assert by_model["object"] == by_model[ABLATION_GROUP]  # paired: same worlds, same seeds
    assert all(p["backend"] == "geff" for *_, p in ran)
    assert summary["ablation"]["aux"] | {"checkpoint": None} == {
        "nav_success": 1.0,
        "object_success": 1.0,
        "n": 4,
        "checkpoint": None,
    }
    assert summary["ablation"]["no_aux"]["object_success"] == 0.0
    assert summary["ablation"]["no_aux"]["checkpoint"].endswith("geff_small_noaux.pt")
    assert summary["object_success"] == 1.0 and summary["trials"] == 4  # headline rates: the aux run only
    assert json.loads(json.dumps(summary)) == summary
    assert json.loads(out.read_text())["summary"]["ablation"] == summary["ablation"]


def test_without_ablation_there_is_no_ablation_block_and_projection_is_the_default(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.setattr(
        bench,
        "run_trial",
        lambda group, d, recipe, spec, seed, perception, *rest: Trial(
            group, recipe[1], d, seed, True, {"reached_target": True, "object_held": True, "part_held": True}
        ),
    )
    monkeypatch.setattr(bench, "frame_to_answer", lambda perception, size: 0.1)
    summary = bench.main(["--suite", "quick", "--out", str(tmp_path / "r.json")])
    assert summary["backend"] == "projection" and "ablation" not in summary
    assert {
        "nav_success",
        "object_success",
        "part_success",
        "overall_success",
        "scene_change_success",
        "lawn_path_fraction",
        "person_collisions",
        "frame_to_answer_s",
    } <= set(summary)


def test_the_summary_reports_the_median_real_time_factor_and_start_up_over_the_trials(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """`real_time_factor` = median of simulated / wall seconds per trial, `startup_s` = median
    start-up; both in the printed summary and in the results file."""
    timings = iter([(10.0, 5.0, 2.0), (30.0, 5.0, 4.0), (20.0, 5.0, 3.0)])  # simulated s, wall s, start-up s

    def fake_trial(group, d, recipe, spec, seed, perception, *rest):  # type: ignore[no-untyped-def]
        simulated, wall, startup = next(timings)
        checks = {"reached_target": True, "object_held": True, "part_held": True}
        return Trial(group, recipe[1], d, seed, True, checks, elapsed_s=simulated, wall_s=wall, startup_s=startup)

    monkeypatch.setattr(bench, "run_trial", fake_trial)
    monkeypatch.setattr(bench, "frame_to_answer", lambda perception, size: 0.1)
    out = tmp_path / "r.json"
    summary = bench.main(["--suite", "quick", "--out", str(out)])
    assert summary["trials"] == 3
    assert summary["real_time_factor"] == 4.0 and summary["startup_s"] == 3.0  # factors 2, 6, 4
    saved = json.loads(out.read_text())["summary"]
    assert (saved["real_time_factor"], saved["startup_s"]) == (4.0, 3.0)


def test_only_runs_the_matching_trials_with_the_seeds_they_have_in_the_full_suite(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ran: list[tuple[str, int]] = []

    def fake_trial(group, description, recipe, spec, seed, *rest):  # type: ignore[no-untyped-def]
        ran.append((description, seed))
        return Trial(group, recipe[1], description, seed, False, {}, "2 navigate_to", "2 navigate_to: stuck")

    monkeypatch.setattr(bench, "run_trial", fake_trial)
    monkeypatch.setattr(bench, "frame_to_answer", lambda perception, size: 0.5)
    full = [description for _, description, _, _ in plan_trials("default", 1, 3, 0)]
    bench.main(["--seed", "3", "--only", "(meeting_room)", "--out", str(tmp_path / "r.json")])

    wanted = [(d, 30_000 + i) for i, d in enumerate(full) if "(meeting_room)" in d]
    assert ran == wanted and len(wanted) >= 1
    assert "FAILED: 2 navigate_to: stuck" in capsys.readouterr().err  # each outcome is printed as it lands


def test_only_without_a_match_names_the_tasks_there_are(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(bench, "run_trial", lambda *a: pytest.fail("a trial ran despite bad arguments"))
    message = _argument_error(capsys, ["--only", "the moon"])
    assert "no trial matches" in message and "(kitchen)" in message


@pytest.mark.parametrize("seed", range(6))
def test_the_person_walks_in_and_stops_on_the_robots_way_before_it_gets_there(seed: int) -> None:
    from sim.catalog import load_world

    rng = _rng_for(seed, "person")
    spec = bench.crossing_person(randomised_world("lab", rng), rng, "workbench")
    (person,) = spec.people
    start = np.array(spec.robot_start[:2])
    goal = np.array(next(r.pose[:2] for r in spec.receptacles if r.label == "workbench"))
    stop = np.array(person.waypoints[-1])
    along = float((stop - start) @ (goal - start) / np.linalg.norm(goal - start) ** 2)
    off_line = float(np.linalg.norm(start + along * (goal - start) - stop))
    assert 0.45 <= along <= 0.6 and off_line < 1e-2  # on the straight way, about half-way
    assert person.waypoints[0] == load_world("lab").people[0].waypoints[1]  # comes in through the door
    walk = float(np.linalg.norm(stop - np.array(person.waypoints[0]))) / person.speed
    robot_there = float(np.linalg.norm(stop - start)) / 0.45
    assert person.start_time + walk <= robot_there - 1.0 + 1e-6 or person.start_time == 0.0


# --- belief against truth, and paraphrased queries ----------------------------------------------


def test_belief_truth_agreement_counts_and_lists_the_successes_ground_truth_denies() -> None:
    trials = [
        Trial("object", "kitchen", "honest success", 0, True, {"object_held": True}, robot_success=True),
        Trial("object", "lab", "claimed, denied", 1, False, {"object_held": False}, robot_success=True),
        Trial("part:mug-handle", "kitchen", "honest failure", 2, False, {"part_held": False}),
        Trial("object", "office", "modest", 3, True, {"object_held": True}, robot_success=False),
    ]
    summary = summarise(trials)
    assert summary["belief_truth_agreement"] == 0.5
    assert summary["false_successes"] == ["claimed, denied"]


def test_a_correct_refusal_agrees_with_truth_and_a_claimed_fetch_of_what_was_not_held_does_not() -> None:
    trials = [  # the refusal judged right; the fetch as asked not done, and the robot said so
        Trial("refusal", "lab", "refused", 0, True, {"refused": True}, robot_success=False, task_done=False),
        Trial("refusal", "lab", "claimed", 1, False, {"refused": False}, robot_success=True, task_done=False),
        Trial("refusal", "lab", "held after all", 2, False, {"refused": False}, robot_success=True, task_done=True),
    ]
    summary = summarise(trials)
    assert summary["refusal_success"] == pytest.approx(1 / 3, abs=1e-4)
    assert summary["belief_truth_agreement"] == pytest.approx(2 / 3, abs=1e-4)
    assert summary["false_successes"] == ["claimed"]


def test_at_least_half_of_the_planned_object_and_part_queries_are_paraphrased() -> None:
    from executive.bench.missions import plan_trials

    said = asked = 0
    for seed in (0, 1, 2):
        for _, description, recipe, _ in plan_trials("default", 2, seed, 4):
            if len(recipe) > 3:
                said, asked = said + recipe[3][0], asked + recipe[3][1]
    assert asked >= 60 and said / asked >= 0.5


def test_a_paraphrase_is_another_name_of_the_thing_and_the_draw_follows_the_seed() -> None:
    import numpy as np

    from executive.bench.missions import paraphrase

    names = ("mug", "cup", "coffee mug")
    draws = [paraphrase(names, np.random.default_rng(s)) for s in range(50)]
    assert {p for p, _ in draws} <= set(names)
    assert all(said == (p != "mug") for p, said in draws)
    assert draws == [paraphrase(names, np.random.default_rng(s)) for s in range(50)]
    assert paraphrase(("screwdriver",), np.random.default_rng(0)) == ("screwdriver", False)


def test_the_default_suite_adds_ten_procedural_worlds_drawn_from_the_seed() -> None:
    from executive.bench.missions import procedural_seed

    plan = plan_trials("default", trials=1, seed=0, procedural=0)
    worlds = [recipe[1] for group, _, recipe, _ in plan if group == "procedural"]
    assert len(worlds) == 10 and len(set(worlds)) == 10
    assert all(w.startswith("procedural:") for w in worlds)
    other = [recipe[1] for group, _, recipe, _ in plan_trials("default", 1, 1, 0) if group == "procedural"]
    assert set(other).isdisjoint(worlds)  # another seed, other worlds
    assert procedural_seed(0, 0, 3) == procedural_seed(0, 0, 3) != procedural_seed(0, 1, 3)
    extra = plan_trials("default", trials=1, seed=0, procedural=2)
    assert sum(g == "procedural" for g, *_ in extra) == 12


def _asked_object(spec, steps):  # type: ignore[no-untyped-def]
    """The world object a fetch trial asks for (by any of its names, on the named receptacle)."""
    from executive.bench.missions import _names
    from sim.judge import names_match, receptacles_named

    search = next(s["search_object"] for s in steps if "search_object" in s)
    on = {r.name for r in receptacles_named(spec, search["within"])}
    matches = [o for o in spec.objects if o.on in on and names_match(search["object"], _names(o)[0])]
    assert matches, search
    return matches


def test_object_trials_ask_only_for_what_fits_and_refusal_trials_for_what_does_not() -> None:
    from executive.bench.missions import graspability

    plan = plan_trials("default", trials=2, seed=3, procedural=0)
    refusals = [(recipe, spec) for group, _, recipe, spec in plan if group == "refusal"]
    assert len(refusals) == 2 * len(INDOOR_WORLDS)  # each indoor world holds something too wide
    for group, _, recipe, spec in plan:
        if group not in ("object", "procedural", "refusal"):
            continue
        asked = [graspability(o) for o in _asked_object(spec, recipe[2])]
        if group == "refusal":  # no part of it fits
            assert not any(g.fits for g in asked), recipe[2]
        else:  # an object-level fetch plans on the whole object, so the whole must fit
            assert all(g.whole_fits for g in asked), (group, recipe[2])


def test_a_scene_change_trial_asks_for_an_object_that_fits_and_appears_after_the_scan() -> None:
    from executive.bench.missions import SCENE_CHANGE_APPEAR_S, graspability

    worlds = set()
    for seed in range(6):
        [(_, description, recipe, spec)] = [t for t in plan_trials("default", 1, seed, 0) if t[0] == "scene_change"]
        [asked] = _asked_object(spec, recipe[2])
        assert graspability(asked).whole_fits, description  # a refusal would test something else
        assert asked.appear_at is not None and SCENE_CHANGE_APPEAR_S[0] <= asked.appear_at <= SCENE_CHANGE_APPEAR_S[1]
        assert f"at {asked.appear_at:.0f} s" in description
        worlds.add(recipe[1])
    assert len(worlds) > 1  # drawn from the seed, not always the lab


def test_graspability_from_the_library_geometry() -> None:
    from executive.bench.missions import graspability
    from sim.world_spec import ObjectSpec

    def of(template: str):  # type: ignore[no-untyped-def]
        return graspability(ObjectSpec(name="x", template=template, on="t"))

    assert of("mug").fits and of("mug").part == "handle" and of("mug").width < 0.03
    assert not of("mug").whole_fits  # by its handle, not as a whole
    assert of("marker").whole_fits
    assert of("marker").fits and abs(of("marker").width - 0.02) < 0.003
    # wider than the swinging jaw holds squarely (about 45 mm at its tips), though the jaws open 68 mm
    for too_wide, mm in (("toy_block", 50), ("can", 64), ("tape", 50), ("sponge", 70)):
        g = of(too_wide)
        assert not g.fits and abs(g.width * 1000 - mm) < 3, (too_wide, g)


def test_wilson_intervals() -> None:
    from executive.bench.missions import wilson

    assert wilson(0, 0) is None
    assert wilson(0, 10) == [0.0, 0.2775]
    assert wilson(10, 10) == [0.7225, 1.0]
    assert wilson(5, 10) == [0.2366, 0.7634]
    assert wilson(54, 60) == [0.7985, 0.9534]


@settings(max_examples=200, deadline=None)
@given(n=st.integers(1, 500), data=st.data())
def test_a_wilson_interval_holds_the_rate_and_narrows_with_more_trials(n, data) -> None:  # type: ignore[no-untyped-def]
    from executive.bench.missions import wilson

    k = data.draw(st.integers(0, n))
    lo, hi = wilson(k, n)
    assert 0.0 <= lo <= k / n + 1e-4 and k / n - 1e-4 <= hi <= 1.0
    lo4, hi4 = wilson(4 * k, 4 * n)
    assert hi4 - lo4 <= hi - lo + 1e-4


def test_the_summary_gives_every_rate_its_interval_and_counts_refusals() -> None:
    trials = [
        Trial("object", "kitchen", "a", 0, True, {"reached_target": True, "object_held": True}),
        Trial("procedural", "procedural:7", "b", 1, False, {"reached_target": True, "object_held": False}),
        Trial("refusal", "kitchen", "c", 2, True, {"refused": True}),
        Trial("refusal", "office", "d", 3, False, {"refused": False}, reason="no width"),
        Trial("lawn", "parking_lot", "e", 4, True, {"reached_target": True}, lawn_fraction=0.0),
    ]
    summary = summarise(trials)
    assert summary["refusal_success"] == 0.5 and summary["n"]["refusal_success"] == 2
    assert summary["object_success"] == 0.5 and summary["procedural_object_success"] == 0.0
    assert summary["avoid_zero_share"] == 1.0
    for key in ("nav_success", "object_success", "refusal_success", "belief_truth_agreement", "avoid_zero_share"):
        lo, hi = summary["intervals"][key]
        assert lo <= summary[key] <= hi
    assert "part_success" not in summary["intervals"]  # no part trials: no interval
