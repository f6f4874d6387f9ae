"""The judge decides success from ground truth and the names people use, never from belief."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sim.judge import AVOID_MAX_FRACTION, Goal, Judge, names_match, normalise
from sim.model_builder import build_model
from sim.pinch import JawContact
from sim.world import Grasp
from sim.world_spec import parse_world

TWO_TABLES = """
name: two_tables
bounds: [[-1, -3], [6, 3]]
robot_start: [0, 0, 0]
regions: [{label: carpet, min: [1.0, -3.0], max: [2.0, 3.0]}]
receptacles:
  - {name: counter, kind: counter, label: kitchen counter, pose: [4, -2, 0], size: [1.2, 0.6, 0.9]}
  - {name: desk, kind: table, label: desk, pose: [4, 2, 0], size: [1.2, 0.6, 0.75]}
objects:
  - {name: counter_mug, template: mug, on: counter}
  - {name: desk_mug, template: mug, on: desk}
  - {name: drill_driver, template: screwdriver, on: desk, at: [0.3, 0.0]}
  - {name: trolley, template: cart, on: desk, at: [-0.4, 0.0]}
"""


@pytest.fixture(scope="module")
def judge() -> Judge:
    spec = parse_world(TWO_TABLES, source="two_tables.yaml")
    built = build_model(spec)
    return Judge(spec, built.objects, {n: np.asarray(p) for n, (p, _) in built.object_home.items()})


def _grasp(instance: str, label: str, parts: tuple[str, ...]) -> Grasp:
    c = JawContact(0, parts[0] if parts else "body", (0.0, 0.0, 0.0), (0.0, 0.0, 1.0))
    return Grasp(instance, label, parts, 1.0, parts, c, c, 175.0)


def _verdict(
    judge: Judge, goal: Goal, grasp: Grasp | None, lifted: float = 0.1, carpet_m: float = 0.0, path_m: float = 10.0
):
    return judge.verdict(goal, (4.0, -1.4), grasp, lifted, {"carpet": carpet_m, "floor": path_m - carpet_m}, path_m)


def test_the_mug_from_the_named_counter_passes_and_the_one_from_the_desk_does_not(judge):
    goal = Goal(target="kitchen counter", object="mug", within="kitchen counter", grasp=True)
    assert _verdict(judge, goal, _grasp("counter_mug", "mug", ("body",))).task_success
    wrong = _verdict(judge, goal, _grasp("desk_mug", "mug", ("body",)))
    assert wrong.checks["object_held"] is False and not wrong.task_success


def test_an_object_is_judged_by_the_names_people_use_for_it(judge):
    for said in ("cup", "the coffee mug", "red mug", "Coffee Cup"):
        goal = Goal(object=said, within="kitchen counter", grasp=True)
        assert _verdict(judge, goal, _grasp("counter_mug", "mug", ("body",))).checks["object_held"], said
    for said in ("bowl", "mu", "mugs and plates", "handle"):
        goal = Goal(object=said, within="kitchen counter", grasp=True)
        assert not _verdict(judge, goal, _grasp("counter_mug", "mug", ("body",))).checks["object_held"], said


def test_a_tools_grip_is_its_handle_and_a_carts_bar_is_its_handle_or_push_bar(judge):
    for part in ("grip", "handle", "the handle", "wooden handle"):
        goal = Goal(object="screwdriver", part=part, grasp=True)
        assert _verdict(judge, goal, _grasp("drill_driver", "screwdriver", ("grip",))).checks["part_held"], part
    shank = _verdict(
        judge, Goal(object="screwdriver", part="handle", grasp=True), _grasp("drill_driver", "screwdriver", ("shank",))
    )
    assert shank.checks["object_held"] and not shank.checks["part_held"]
    for part in ("bar", "handle", "push bar"):
        goal = Goal(object="trolley", part=part, grasp=True)
        assert _verdict(judge, goal, _grasp("trolley", "cart", ("bar",))).checks["part_held"], part


def test_a_part_under_one_jaw_only_is_not_held_by_that_part(judge):
    # The pinch's parts are those under BOTH jaws: handle under one and body under the other is none.
    goal = Goal(object="mug", part="handle", within="desk", grasp=True)
    verdict = _verdict(judge, goal, _grasp("desk_mug", "mug", ()))
    assert verdict.checks["object_held"] and not verdict.checks["part_held"]


def test_nothing_held_or_not_lifted_fails_a_grasp(judge):
    goal = Goal(object="mug", grasp=True)
    assert not _verdict(judge, goal, None).task_success
    assert not _verdict(judge, goal, _grasp("desk_mug", "mug", ("body",)), lifted=0.01).task_success


def test_staying_off_means_at_most_two_percent_of_the_path_on_the_region(judge):
    goal = Goal(target="kitchen counter", avoid=("carpet", "person"))
    assert _verdict(judge, goal, None, carpet_m=0.0).task_success
    assert _verdict(judge, goal, None, carpet_m=AVOID_MAX_FRACTION * 10.0 * 0.99).task_success
    crossed = _verdict(judge, goal, None, carpet_m=2.4)  # 24 % of the path across the carpet
    assert crossed.checks["reached_target"] and not crossed.checks["stayed_off"]
    assert not crossed.task_success


def test_no_checks_is_no_success(judge):
    assert not _verdict(judge, Goal(), None).task_success


@given(st.text(max_size=40))
def test_normalising_is_idempotent_and_never_raises(text):
    once = normalise(text)
    assert normalise(once) == once


@given(st.sampled_from(["mug", "cup", "coffee mug"]), st.sampled_from(["", "red ", "the ", "a big "]))
def test_adjectives_and_articles_before_a_name_still_name_it(name, prefix):
    assert names_match(prefix + name, ("mug", "cup", "coffee mug"))


def test_a_refusal_counts_only_without_success_in_time_and_naming_the_width() -> None:
    """Asked for what the jaws cannot hold: a refusal must claim no success, end within 30 s of
    reaching the receptacle, and name the measured width beside the jaws' 68 mm."""
    from sim.judge import refusal_check

    why = "grasp: plan_grasp: part is 52 mm thick across the jaws at its narrowest; the Z1's jaws open 68 mm"
    assert refusal_check(False, why, elapsed_s=70.0, arrived_s=45.0)
    assert not refusal_check(True, why, elapsed_s=70.0, arrived_s=45.0)  # claimed a success
    assert not refusal_check(False, why, elapsed_s=90.0, arrived_s=45.0)  # 45 s after arriving
    assert not refusal_check(False, "grasp slipped after closing", elapsed_s=50.0, arrived_s=45.0)
    assert not refusal_check(False, "the jaws open 68 mm", elapsed_s=50.0, arrived_s=45.0)  # no width
    assert not refusal_check(False, why, elapsed_s=35.0, arrived_s=None)  # never arrived: counted from 0


@given(width=st.integers(1, 200), jaw=st.sampled_from([68, 67, 69]))
def test_names_width_wants_the_jaws_and_another_figure(width: int, jaw: int) -> None:
    from sim.judge import names_width

    reason = f"part is {width} mm thick; the jaws open {jaw} mm"
    figures = {width, jaw}
    assert names_width(reason) == (68 in figures and len(figures) == 2)
