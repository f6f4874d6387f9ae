"""Missions that parse but make no sense: a target that is also avoided, a person or a patch of
ground to grasp, an object named only "the thing". Refused with the reason, as `(loc, message)`
problems that `executive.missions.loader` turns into `file:line` errors and `executive.language.parser`
into task errors."""

from __future__ import annotations

from typing import Any

from executive.missions.model import Mission, step_name

#: Words for people: never something to grasp.
PERSON_WORDS = frozenset(
    {
        "person",
        "people",
        "man",
        "men",
        "woman",
        "women",
        "child",
        "children",
        "kid",
        "kids",
        "human",
        "humans",
        "boy",
        "girl",
        "baby",
        "someone",
        "somebody",
        "pedestrian",
        "passer-by",
        "operator",
        "me",
        "you",
        "him",
        "her",
        "them",
        "us",
    }
)
#: Words for the ground: a region to walk on or avoid, never something to grasp.
GROUND_WORDS = frozenset(
    {
        "floor",
        "lawn",
        "road",
        "carpet",
        "tile",
        "sidewalk",
        "ground",
        "grass",
        "rug",
        "street",
        "pavement",
        "driveway",
        "field",
        "parking lot",
        "path",
    }
)
#: Words that do not say what the object is.
VAGUE_WORDS = frozenset(
    {
        "thing",
        "things",
        "object",
        "objects",
        "stuff",
        "something",
        "anything",
        "item",
        "items",
        "it",
        "one",
        "whatever",
        "that",
        "this",
    }
)


def _same_place(a: str, b: str) -> bool:
    return " ".join(a.lower().split()) == " ".join(b.lower().split())


def check_meaning(mission: Mission) -> list[tuple[tuple[Any, ...], str]]:
    """Missions that parse but make no sense, as (loc, message): see the module docstring."""
    problems: list[tuple[tuple[Any, ...], str]] = []
    avoided: list[str] = []
    for index, step in enumerate(mission.steps):
        name = step_name(step)
        params = getattr(step, name)
        loc = ("steps", index, name)
        if name == "navigate_to":
            avoided = list(params.avoid)
            if any(_same_place(params.target, area) for area in avoided):
                problems.append(
                    (
                        (*loc, "avoid"),
                        f"the target '{params.target}' is also an area to avoid: "
                        "the robot cannot go there and stay off it",
                    )
                )
        elif name == "search_object":
            head = params.object.lower().split()[-1]
            if params.object.lower() in VAGUE_WORDS or head in VAGUE_WORDS:
                problems.append(
                    (
                        (*loc, "object"),
                        f"'{params.object}' does not say what to look for; name the object (e.g. 'the red mug')",
                    )
                )
            if params.within is not None and any(_same_place(params.within, a) for a in avoided):
                problems.append(
                    ((*loc, "within"), f"'{params.within}' is where the object is and also an area to avoid")
                )
        elif name == "grasp":
            located = next((s for s in reversed(mission.steps[:index]) if step_name(s) == "search_object"), None)
            if located is None:
                continue
            text = located.search_object.object.lower()
            head = text.split()[-1]
            if head in PERSON_WORDS or text in PERSON_WORDS:
                problems.append((loc, f"'{located.search_object.object}' is a person: the robot never grasps people"))
            elif head in GROUND_WORDS or text in GROUND_WORDS:
                problems.append(
                    (loc, f"'{located.search_object.object}' is a region of ground, not an object to grasp")
                )
    return problems
