"""The JSON Schema of mission files, accepting exactly what `geff validate` accepts structurally.

pydantic's schema describes the models after their `mode="before"` validators have run, so it
misses the shorthands the loader reads; they are added here:

- `perception: geff` (a backend name for `{backend: geff}`);
- a single text where a list of texts goes (`until: table`, `avoid: lawn`, `negatives: cup`:
  every skill's `skills.spec.TextList`);
- a step without parameters (`- grasp:`, i.e. `{grasp: null}`) for the steps whose parameters
  all have defaults (`explore`, `wrist_multiview`, `part_query`, `grasp`, and any plugin's);
- `task` or `steps`, not both (a `task` with an empty `steps` list is still accepted, as by the
  validator), and the perception `connect` endpoint's prefixes.

Beyond a schema (a `$comment` in the output says so): the step-order rules
(`mission_loader.check_step_order`) and whether a `task` text parses (`language.parse_task`).
Units: lengths m, times s of the run's clock, angles degrees (everywhere a user types one).
Inputs are JSON values (YAML's own types): the validator is strict on types too, so a boolean or
a quoted number where a number goes is refused by both.
"""

from __future__ import annotations

import copy
from typing import Any

from skills.spec import ONE_OR_MANY

_CONNECT_PATTERN = "^(tcp/|tls/|udp/|quic/|unixsock-stream/)"
UNITS = "lengths m, times s (the run's clock), angles degrees (start.yaw, world files, --pose, --arm)"


def _text_or_list(prop: dict[str, Any]) -> dict[str, Any]:
    item = prop["items"]
    rest = {k: v for k, v in prop.items() if k not in ("type", "items", "maxItems")}
    return {**rest, "anyOf": [item, {"type": "array", "items": item, "maxItems": prop.get("maxItems", 16)}]}


def _optional_params(defs: dict[str, Any]) -> None:
    """`{step: null}` where the step's parameters have no required key."""
    for name, model in defs.items():
        if not name.endswith("Step"):
            continue
        ((key, prop),) = model["properties"].items()
        params = defs[prop["$ref"].split("/")[-1]]
        if not params.get("required"):
            model["properties"][key] = {"anyOf": [prop, {"type": "null"}]}


def _task_xor_steps(schema: dict[str, Any]) -> None:
    schema["anyOf"] = [
        {"title": "a task", "required": ["task"], "properties": {"task": {"type": "string"}, "steps": {"maxItems": 0}}},
        {"title": "steps", "required": ["steps"], "properties": {"task": {"type": "null"}, "steps": {"minItems": 1}}},
    ]


def build_schema(pydantic_schema: dict[str, Any]) -> dict[str, Any]:
    """The mission schema from `Mission.model_json_schema()` (not modified)."""
    schema = copy.deepcopy(pydantic_schema)
    defs = schema["$defs"]
    for model in defs.values():  # every skill's `TextList` (skills.spec), built-in or a plugin's
        for key, prop in list(model.get("properties", {}).items()):
            if prop.pop(ONE_OR_MANY, False):
                model["properties"][key] = _text_or_list(prop)
    _optional_params(defs)
    backends = defs["PerceptionConfig"]["properties"]["backend"]["enum"]
    schema["properties"]["perception"] = {
        "anyOf": [
            {"$ref": "#/$defs/PerceptionConfig"},
            {"type": "string", "enum": backends, "description": "short for {backend: NAME}"},
        ]
    }
    connect = defs["PerceptionConfig"]["properties"]["connect"]
    connect["anyOf"] = [{"type": "string", "pattern": _CONNECT_PATTERN}, {"type": "null"}]
    _task_xor_steps(schema)
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "geff mission"
    schema["description"] = (schema.get("description", "") + f" Units: {UNITS}.").strip()
    schema["$comment"] = (
        "geff validate also checks what a schema cannot: the step order (wrist_multiview, "
        "part_query and grasp need a search_object after the last navigate_to/explore), "
        "that a task text parses, that the steps make sense (no grasping a person or the "
        "ground, no target that is also avoided), and the world's own file."
    )
    return schema
