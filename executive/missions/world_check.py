"""A mission's world, loaded and checked before anything runs.

`geff validate`, `geff run` and `geff task` (also `--dry-run`) load the world a mission names
the same hostile-input-safe way as the mission itself: a world file must be a regular file,
bounded while read, without deep nesting or alias bombs, and its own problems are reported
with the world file's line. A world that loads is then checked against the mission: the
receptacles and places it names must exist there (simulation only: a real robot's room is
not a world file).
"""

from __future__ import annotations

import difflib
import os
from typing import Any

from executive.missions.issues import MissionIssue
from executive.missions.model import Mission, step_name
from executive.missions.safe_yaml import YamlInputError, load_located, read_regular_file

#: World files are bigger than missions (many objects), still a few tens of kB.
MAX_WORLD_BYTES = 1024 * 1024
MAX_WORLD_NODES = 200_000


def _did_you_mean(text: str, choices: list[str]) -> str:
    hint = difflib.get_close_matches(text, choices, n=1, cutoff=0.6)
    return f"; did you mean '{hint[0]}'?" if hint else ""


def load_mission_world(world: str, source: str, line: int) -> tuple[Any, list[MissionIssue]]:
    """(WorldSpec or None, issues) for the mission field `world` at `source:line`."""
    from sim.catalog import BUILTIN_WORLDS, PROCEDURAL_PREFIX, load_world
    from sim.world_spec import WorldSpecError, parse_world

    def issue(message: str) -> list[MissionIssue]:
        return [MissionIssue(source, line, "world", message)]

    try:
        if world in BUILTIN_WORLDS or world.startswith(PROCEDURAL_PREFIX):
            return load_world(world), []
        if not world.endswith((".yaml", ".yml")) and "/" not in world and not os.path.lexists(world):
            return None, issue(
                f"unknown world '{world}' (built-in: {', '.join(BUILTIN_WORLDS)}; or "
                f"procedural:SEED, or a .yaml file){_did_you_mean(world, list(BUILTIN_WORLDS))}"
            )
        raw = read_regular_file(world, MAX_WORLD_BYTES)
        load_located(raw, max_bytes=MAX_WORLD_BYTES, max_nodes=MAX_WORLD_NODES)  # depth, aliases, binary
        return parse_world(raw.decode("utf-8"), source=world), []
    except YamlInputError as error:
        where = f"{world}:{error.line}: " if error.line else f"{world}: "
        return None, issue(where + error.message)
    except WorldSpecError as error:
        return None, [MissionIssue(source, line, "world", text) for text in error.lines()]


def _norm(text: str) -> str:
    return " ".join(text.lower().replace("_", " ").split())


def names_match(text: str, label: str) -> bool:
    """'table' matches 'dining table', 'kitchen counter' matches 'counter', 'red apple' 'apple'."""
    a, b = _norm(text), _norm(label)
    return a == b or b.endswith(" " + a) or a.endswith(" " + b) or a.split()[-1] == b.split()[-1]


def _object_labels(spec: Any) -> list[str]:
    from sim.object_library import TEMPLATES

    labels = []
    for obj in spec.objects:
        template = TEMPLATES.get(obj.template) if obj.template else None
        labels.append(obj.label or (template.label if template is not None else obj.name))
    return labels


def world_names(spec: Any) -> dict[str, list[str]]:
    """What a mission can name in `spec`: receptacles (labels and names), regions, objects."""
    receptacles = sorted({r.label for r in spec.receptacles} | {_norm(r.name) for r in spec.receptacles})
    return {
        "receptacles": receptacles,
        "regions": sorted({r.label for r in spec.regions}),
        "objects": sorted(set(_object_labels(spec))),
    }


def check_against_world(mission: Mission, spec: Any, world: str) -> list[tuple[tuple[Any, ...], str]]:
    """Places the mission names that `spec` lacks, as (loc, message)."""
    names = world_names(spec)
    problems: list[tuple[tuple[Any, ...], str]] = []

    def missing(text: str, kinds: tuple[str, ...]) -> str | None:
        choices = [n for kind in kinds for n in names[kind]]
        if any(names_match(text, choice) for choice in choices):
            return None
        listed = ", ".join(names["receptacles"]) or "none"
        return (
            f"world '{world}' has no {' or '.join(k.rstrip('s') for k in kinds)} '{text}' "
            f"(receptacles: {listed}){_did_you_mean(_norm(text), choices)}"
        )

    for index, step in enumerate(mission.steps):
        name = step_name(step)
        if name == "navigate_to":
            why = missing(step.navigate_to.target, ("receptacles", "regions", "objects"))
            if why:
                problems.append((("steps", index, name, "target"), why))
        elif name == "search_object" and step.search_object.within is not None:
            why = missing(step.search_object.within, ("receptacles",))
            if why:
                problems.append((("steps", index, name, "within"), why))
    return problems
