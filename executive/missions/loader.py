"""Loading and validating mission files: every problem as `file:line: field: message`.

Validation has three stages, each reporting all the problems it finds:
1. safe YAML (size, binary, nesting, alias bombs, syntax) -> plain data with line numbers;
2. the pydantic model (types, ranges, unknown keys, one-key steps), built from the registered
   skills after the mission's `plugins:` are imported;
3. step order, from the skills' blackboard keys: a step whose `reads` no earlier step has
   written (or a later one has made stale) is an error, not a runtime surprise (a part query
   with no object located before it, a grasp with nothing located).
A `task` text is parsed into steps here, so a file with an unparseable task fails validation.
4. meaning: a target that is also an area to avoid, a person or a patch of ground to grasp, an
   object that says nothing ("the thing") are errors with the reason.
`load_mission` reads only regular files, bounded while reading, and (by default) loads and
checks the mission's world too (`executive.missions.world_check`).
"""

from __future__ import annotations

import difflib
from pathlib import Path as FsPath
from typing import Any, Callable

from pydantic import BaseModel, ValidationError

from executive.missions.issues import MissionError, MissionIssue, format_field
from executive.missions.meaning import check_meaning
from executive.missions.model import Mission, step_name, step_names, validate_mission
from executive.missions.safe_yaml import LocatedData, YamlInputError, load_located, read_regular_file
from skills.registry import PluginError, plan_steps, specs


def _normalise_loc(loc: tuple[Any, ...]) -> tuple[Any, ...]:
    # A tagged union repeats the tag: ('steps', 0, 'explore', 'explore', 'until').
    if len(loc) >= 4 and loc[0] == "steps" and loc[2] in specs() and loc[3] == loc[2]:
        return loc[:3] + loc[4:]
    return loc


def _allowed_keys(model: type[BaseModel] | None) -> list[str]:
    return sorted(model.model_fields) if model is not None else []


def _model_at(loc: tuple[Any, ...]) -> type[BaseModel] | None:
    """The pydantic model that owns the mapping at `loc` (for unknown-key hints)."""
    from executive.missions import model as m

    if not loc:
        return m.Mission
    if loc[0] == "perception" and len(loc) == 1:
        return m.PerceptionConfig
    if loc[0] == "timeouts" and len(loc) == 1:
        return m.mission_model().model_fields["timeouts"].annotation  # type: ignore[return-value]
    if loc[0] == "start" and len(loc) == 1:
        return m.StartPose
    if loc[0] == "steps" and len(loc) == 3 and loc[2] in specs():
        return specs()[loc[2]].params
    return None


def _message(error: dict[str, Any], loc: tuple[Any, ...]) -> str:
    kind = error["type"]
    if kind == "extra_forbidden":
        key = str(loc[-1])
        allowed = _allowed_keys(_model_at(loc[:-1]))
        hint = difflib.get_close_matches(key, allowed, n=1)
        suffix = f"; did you mean '{hint[0]}'?" if hint else ""
        return f"unknown key (allowed: {', '.join(allowed)}){suffix}"
    if kind == "missing":
        return "required key is missing"
    if kind == "unknown_step":
        value = error.get("input")
        if isinstance(value, dict) and len(value) == 1:
            key = str(next(iter(value)))
            names = step_names()
            hint = difflib.get_close_matches(key, names, n=1)
            suffix = f"; did you mean '{hint[0]}'?" if hint else ""
            return f"unknown step '{key}' (steps: {', '.join(names)}){suffix}"
        if isinstance(value, dict):
            return f"a step must have exactly one key (the step name), found {len(value)}"
        return f"a step must be a mapping like '- explore: {{...}}', found {type(value).__name__}"
    msg = str(error["msg"])
    return msg[len("Value error, ") :] if msg.startswith("Value error, ") else msg


_KEY_WORDS = {
    "/geff/object_cluster": "an object located",
    "/geff/grasp_plan": "something located to grasp",
    "/geff/receptacle_cluster": "a receptacle reached",
}


def _what(key: str) -> str:
    return _KEY_WORDS.get(key, f"'{key}' on the blackboard")


def check_step_order(mission: Mission) -> list[tuple[tuple[Any, ...], str]]:
    """Problems with the order of steps, as (loc, message); empty when the order can work.
    The walk over the blackboard keys is `skills.registry.plan_steps`, the tree builder's too."""
    all_specs = specs()
    writers: dict[str, list[str]] = {}
    clearers: dict[str, list[str]] = {}
    for name, spec in all_specs.items():
        for key in spec.writes:
            writers.setdefault(key, []).append(name)
        for key in spec.clears:
            clearers.setdefault(key, []).append(name)
    problems: list[tuple[tuple[Any, ...], str]] = []
    for index, plan in enumerate(plan_steps(mission.step_names())):
        if plan.missing:
            message = _order_message(plan.name, list(plan.missing), writers, clearers, prepared=plan.prepared_missing)
            problems.append((("steps", index, plan.name), message))
    return problems


def _order_message(
    name: str, missing: list[str], writers: dict[str, list[str]], clearers: dict[str, list[str]], prepared: bool = False
) -> str:
    key = missing[0]
    adds = " or ".join(writers.get(key, [])) or "a step that writes it"
    after = "/".join(sorted(set(clearers.get(key, []))))
    where = f" after the last {after}" if after else ""
    if prepared:
        return f"{name} has nothing located to grasp (add {adds}, and part_query for a part,{where})"
    return f"{name} needs {_what(key)} before it (add a {adds} step{where})"


def validate_data(located: LocatedData, source: str) -> Mission:
    """Validate plain data (with lines) into a Mission with its steps resolved; MissionError."""
    if not isinstance(located.data, dict):
        raise MissionError(
            [
                MissionIssue(
                    source, 1, "", "a mission file must be a mapping of keys (name, world, perception, task or steps)"
                )
            ]
        )
    try:
        mission = validate_mission(located.data)
    except PluginError as exc:
        raise MissionError([MissionIssue(source, located.line_of(("plugins",)), "plugins", str(exc))]) from None
    except ValidationError as exc:
        issues = []
        for error in exc.errors():
            loc = _normalise_loc(tuple(error["loc"]))
            issues.append(MissionIssue(source, located.line_of(loc), format_field(loc), _message(error, loc)))
        raise MissionError(issues) from None
    if mission.task is not None:
        from executive.language.parser import TaskParseError, parse_task

        try:
            parsed = parse_task(mission.task, name=mission.name, world=mission.world)
        except TaskParseError as exc:
            raise MissionError([MissionIssue(source, located.line_of(("task",)), "task", str(exc))]) from None
        mission = mission.model_copy(update={"steps": parsed.steps})
    problems = check_step_order(mission) + check_meaning(mission)
    if problems:
        line_loc = (lambda loc: loc) if mission.task is None else (lambda loc: ("task",))
        raise MissionError(
            [MissionIssue(source, located.line_of(line_loc(loc)), format_field(loc), msg) for loc, msg in problems]
        )
    return mission


def parse_mission(raw: bytes | str, source: str = "<mission>") -> Mission:
    """Parse and validate mission YAML text; MissionError lists every problem."""
    try:
        located = load_located(raw)
    except YamlInputError as exc:
        raise MissionError([MissionIssue(source, exc.line or 1, "", exc.message)]) from None
    return validate_data(located, source)


def load_mission(path: str | FsPath, check_world: bool = True) -> Mission:
    """Read and validate a mission file (and its world, unless `check_world` is False);
    MissionError (with file:line) on any problem. Only a regular file is read, and never more
    than `safe_yaml.MAX_BYTES` of it."""
    source = str(path)
    try:
        raw = read_regular_file(path)
    except YamlInputError as exc:
        raise MissionError([MissionIssue(source, exc.line or 1, "", exc.message)]) from None
    try:
        located = load_located(raw)
    except YamlInputError as exc:
        raise MissionError([MissionIssue(source, exc.line or 1, "", exc.message)]) from None
    mission = validate_data(located, source)
    if check_world:
        world_line = located.line_of(("world",)) if "world" in located.data else 1
        by_task = mission.task is not None
        check_mission_world(mission, source, world_line, lambda loc: located.line_of(("task",) if by_task else loc))
    return mission


def check_mission_world(
    mission: Mission, source: str, line: int = 1, line_of: Callable[[tuple[Any, ...]], int] | None = None
) -> Any:
    """Load `mission.world` safely and check the places the mission names exist there; returns
    the WorldSpec, MissionError otherwise (the world file's own line in each message).
    `line`: where the mission says `world`; `line_of(loc)`: where a step field is."""
    from executive.missions.world_check import check_against_world, load_mission_world

    spec, issues = load_mission_world(mission.world, source, line)
    if issues:
        raise MissionError(issues)
    problems = check_against_world(mission, spec, mission.world)
    if problems:
        where = line_of or (lambda loc: line)
        raise MissionError([MissionIssue(source, where(loc), format_field(loc), msg) for loc, msg in problems])
    return spec


def mission_to_yaml(mission: Mission) -> str:
    """The mission as the YAML a user would write (steps spelled out, defaults left out)."""
    import yaml

    data = mission.model_dump(mode="json", exclude_defaults=True, exclude={"steps"})
    data.pop("task", None)
    data["name"] = mission.name
    data["world"] = mission.world
    steps = []
    for step in mission.steps:
        name = step_name(step)
        params = getattr(step, name).model_dump(mode="json", exclude_defaults=True)
        steps.append({name: params})
    ordered = {k: data[k] for k in ("name", "description", "world", "perception") if k in data}
    if mission.task is not None:
        ordered["description"] = mission.task
    ordered.update({k: v for k, v in data.items() if k not in ordered})
    ordered["steps"] = steps
    return yaml.safe_dump(ordered, sort_keys=False, default_flow_style=None, width=100)
