"""The example missions in missions/: each validates, and names things its world really has."""

from __future__ import annotations

from pathlib import Path

import pytest

from executive.missions.loader import load_mission
from executive.missions.model import step_name

MISSIONS = sorted((Path(__file__).resolve().parents[2] / "missions").glob("*.yaml"))
PAPER_EXPERIMENTS = {
    "fetch_banana",
    "mug_by_handle",
    "tool_by_grip",
    "cart_by_bar",
    "lawn_navigation",
    "scene_change",
    "person_walks_in",
}


def test_there_is_an_example_for_each_of_the_papers_experiments() -> None:
    assert PAPER_EXPERIMENTS <= {p.stem for p in MISSIONS}


@pytest.mark.parametrize("path", MISSIONS, ids=lambda p: p.stem)
def test_each_example_mission_validates_and_matches_its_world(path: Path) -> None:
    from sim.catalog import load_world
    from sim.object_library import TEMPLATES

    mission = load_mission(path)
    world = load_world(mission.world)
    receptacles = {r.label for r in world.receptacles}
    labels = {o.label or TEMPLATES[o.template].label for o in world.objects if o.template or o.label}
    regions = {r.label for r in world.regions}
    for step in mission.steps:
        name = step_name(step)
        if name == "navigate_to":
            assert step.navigate_to.target in receptacles, (path.name, step.navigate_to.target)
            for area in step.navigate_to.avoid:
                assert area in regions or area == "person", (path.name, area)
        if name == "search_object":
            assert step.search_object.object in labels, (path.name, step.search_object.object)
            assert step.search_object.within in receptacles
