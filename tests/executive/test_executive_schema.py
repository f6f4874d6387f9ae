"""`geff schema` accepts exactly what `geff validate` accepts (beyond a schema's reach: step order
and whether a task text parses), checked with jsonschema both ways over generated missions."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import jsonschema
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from executive.cli import main
from executive.missions.loader import MissionError, parse_mission
from executive.missions.model import mission_json_schema

ROOT = Path(__file__).resolve().parents[2]
VALIDATOR = jsonschema.Draft202012Validator(mission_json_schema())


def mission_strategy(with_errors: bool) -> st.SearchStrategy[dict[str, Any]]:
    """Missions as plain data: valid ones only, or (with_errors) now and then a value near or past a
    constraint (texts empty, blank, long; numbers out of range; wrong types; unknown keys)."""

    # Mostly valid values, now and then one near or past a constraint (texts empty, blank, long,
    # unicode; numbers out of range; wrong types), so both outcomes are drawn often.
    def mostly(good: st.SearchStrategy[Any], bad: st.SearchStrategy[Any]) -> st.SearchStrategy[Any]:
        return st.one_of(good, good, good, good, good, good, bad) if with_errors else good

    GOOD_TEXT = st.sampled_from(["table", "kitchen counter", "é mug", "lawn", "x" * 200])
    BAD_TEXT = st.sampled_from(["", "  ", "\t", "x" * 201])
    WRONG = st.sampled_from([True, False, None, "10", "x", [1], {"a": 1}])
    TEXT = mostly(GOOD_TEXT, st.one_of(BAD_TEXT, WRONG))
    TEXTS = mostly(
        st.one_of(GOOD_TEXT, st.lists(GOOD_TEXT, max_size=3)),
        st.one_of(st.lists(TEXT, max_size=3), st.lists(GOOD_TEXT, min_size=17, max_size=17), WRONG),
    )

    def number(lo: float, hi: float, open_lo: bool = False) -> st.SearchStrategy[Any]:
        first = math.ceil(lo) + (1 if open_lo and lo == math.ceil(lo) else 0)
        good = st.floats(lo, hi, exclude_min=open_lo, allow_nan=False) | st.integers(first, math.floor(hi))
        bad = st.sampled_from([lo - 1, hi + 1, lo if open_lo else hi + 0.5]) | WRONG
        return mostly(good, bad)

    def integer(lo: int, hi: int) -> st.SearchStrategy[Any]:
        return mostly(st.integers(lo, hi), st.sampled_from([lo - 1, hi + 1, 1.5]) | WRONG)

    PARAMS: dict[str, dict[str, st.SearchStrategy[Any]]] = {
        "explore": {"until": TEXTS, "negatives": TEXTS},
        "navigate_to": {"target": TEXT, "avoid": TEXTS, "negatives": TEXTS},
        "search_object": {"object": TEXT, "within": st.one_of(TEXT, st.none()), "negatives": TEXTS},
        "wrist_multiview": {"views": integer(1, 12)},
        "part_query": {"part": TEXT, "negatives": TEXTS},
        "grasp": {"method": mostly(st.just("open_push_close"), st.just("pinch"))},
    }
    REQUIRED = {"navigate_to": "target", "search_object": "object"}
    COMMON = {"retries": integer(0, 20), "timeout": number(0.1, 86_400)}
    TASKS = [
        "grasp the mug by its handle on the kitchen counter",
        "go to the printer and stay off the lawn",
        "find the apple",
        "make me a sandwich",
        "",
    ]
    # A step order that validate accepts, so that the structural checks decide most draws.
    ORDERS = [
        ["explore", "navigate_to", "search_object", "wrist_multiview", "part_query", "grasp"],
        ["navigate_to", "search_object", "grasp"],
        ["explore", "navigate_to"],
        ["explore"],
        ["search_object", "part_query", "grasp"],
    ]

    @st.composite
    def params(draw: st.DrawFn, step: str) -> Any:
        if with_errors and draw(st.integers(0, 29)) == 0:
            return draw(WRONG)
        if step not in REQUIRED and draw(st.integers(0, 3)) == 0:
            return None  # `- grasp:`
        pool = {**PARAMS[step], **COMMON}
        keys = draw(st.lists(st.sampled_from(sorted(pool)), unique=True, max_size=3))
        out = {k: draw(pool[k]) for k in keys}
        if step in REQUIRED and (not with_errors or draw(st.integers(0, 15))):
            out.setdefault(REQUIRED[step], draw(TEXT))
        if with_errors and draw(st.integers(0, 29)) == 0:
            out["bogus"] = 1
        return out

    @st.composite
    def steps(draw: st.DrawFn) -> Any:
        order = list(draw(st.sampled_from(ORDERS)))
        mutation = draw(st.integers(0, 19)) if with_errors else -1
        if mutation == 0:
            order.reverse()  # usually an order validate refuses
        out: list[Any] = [{name: draw(params(name))} for name in order]
        if mutation == 1:
            out.append("grasp")  # a bare string, not a mapping
        if mutation == 2:
            out.append({"serch_object": {"object": "mug"}})
        if mutation == 3:
            out.append({"grasp": None, "explore": None})
        return out

    PERCEPTION = st.one_of(
        mostly(st.sampled_from(["geff", "projection"]), st.sampled_from(["clip", 3, None])),
        st.fixed_dictionaries(
            {},
            optional={
                "backend": mostly(st.sampled_from(["geff", "projection"]), st.just("nerf")),
                "connect": mostly(st.sampled_from(["tcp/127.0.0.1:7447", None]), st.just("http://x")),
                "timeout": number(0.01, 100),
                "grid": st.fixed_dictionaries({}, optional={"resolution": number(0.01, 1)}),
            },
        ),
    )

    @st.composite
    def missions(draw: st.DrawFn) -> dict[str, Any]:
        optional = {
            "world": TEXT,
            "perception": PERCEPTION,
            "retries": integer(0, 20),
            "rate_hz": number(0.1, 1000),
            "seed": st.one_of(st.none(), integer(0, 2**32 - 1)),
            "battery_min": number(0, 1),
            "description": mostly(st.one_of(st.none(), st.just("a run")), st.just("x" * 2001)),
            "timeouts": st.fixed_dictionaries(
                {}, optional={"explore": number(0.1, 86_400), "mission": number(0.1, 86_400)}
            ),
            "start": st.fixed_dictionaries(
                {"x": number(-1000, 1000), "y": number(-1000, 1000)}, optional={"yaw": number(-360, 360)}
            ),
        }
        data = draw(st.fixed_dictionaries({}, optional=optional))
        if not with_errors or draw(st.integers(0, 19)):
            data["name"] = draw(
                mostly(st.sampled_from(["fetch-apple", "m 1", "M.2"]), st.sampled_from(["-bad", "", 5]))
            )
        which = draw(st.integers(0, 9)) if with_errors else draw(st.integers(1, 8))
        if which <= 6:
            data["steps"] = draw(steps()) if which else draw(WRONG)
        elif which <= 8:
            data["task"] = draw(st.sampled_from(TASKS if with_errors else TASKS[:3]))
            if which == 8:
                data["steps"] = draw(st.sampled_from([[], [{"explore": None}]] if with_errors else [[]]))
        if with_errors and draw(st.integers(0, 29)) == 0:
            data["colour"] = "red"
        return data

    return missions()


VALID = mission_strategy(with_errors=False)
ANY = mission_strategy(with_errors=True)


BEYOND_SCHEMA = (
    "needs an object located before it",
    "has nothing located to grasp",
    # the meaning checks (executive.missions.meaning.check_meaning): no schema says what a word means
    "also an area to avoid",
    "does not say what to look for",
    "is a person",
    "is a region of ground",
)


def _validate(data: dict[str, Any]) -> tuple[bool, bool]:
    """(accepted by `geff validate`, refused only for what a schema cannot express)."""
    try:
        parse_mission(yaml.safe_dump(data, sort_keys=False), "m.yaml")
    except MissionError as exc:
        beyond = all(
            i.field == "task" and data.get("task") or any(b in i.message for b in BEYOND_SCHEMA) for i in exc.issues
        )
        return False, beyond
    return True, False


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(VALID)
def test_a_valid_mission_passes_both(data: dict[str, Any]) -> None:
    accepted, beyond_schema = _validate(data)
    assert accepted or beyond_schema, data
    assert VALIDATOR.is_valid(data), [e.message for e in VALIDATOR.iter_errors(data)]


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(ANY)
def test_the_schema_accepts_what_validate_accepts_and_the_reverse(data: dict[str, Any]) -> None:
    accepted, beyond_schema = _validate(data)
    schema_ok = VALIDATOR.is_valid(data)
    if accepted:
        assert schema_ok, [e.message for e in VALIDATOR.iter_errors(data)]
    else:
        assert not schema_ok or beyond_schema, f"validate refused what the schema accepts: {data}"


SHORTHANDS = """\
name: shorthands
perception: geff
steps:
  - explore: {until: kitchen counter}
  - navigate_to: {target: kitchen counter, avoid: lawn}
  - search_object: {object: mug, within: kitchen counter, negatives: cup}
  - wrist_multiview:
  - part_query: {part: handle}
  - grasp:
"""


def test_the_shorthands_validate_and_pass_the_schema(tmp_path: Path) -> None:
    parse_mission(SHORTHANDS, "s.yaml")
    assert VALIDATOR.is_valid(yaml.safe_load(SHORTHANDS))


@pytest.mark.parametrize(
    "text",
    [
        "name: both\ntask: find the apple\nsteps:\n  - explore:\n",
        "name: neither\n",
        "name: m\nsteps:\n  - grasp: {retries: true}\n",
        "name: m\nrate_hz: '10'\nsteps:\n  - grasp:\n",
        "name: m\nsteps:\n  - navigate_to:\n",
    ],
)
def test_what_validate_refuses_the_schema_refuses(text: str) -> None:
    with pytest.raises(MissionError):
        parse_mission(text, "m.yaml")
    assert not VALIDATOR.is_valid(yaml.safe_load(text))


def test_every_shipped_mission_passes_the_printed_schema(capsys) -> None:  # type: ignore[no-untyped-def]
    assert main(["schema"]) == 0
    printed = jsonschema.Draft202012Validator(json.loads(capsys.readouterr().out))
    files = sorted((ROOT / "missions").glob("*.yaml"))
    assert files
    for path in files:
        assert printed.is_valid(yaml.safe_load(path.read_text())), path


def test_the_schema_states_the_units() -> None:
    schema = mission_json_schema()
    assert "angles degrees" in schema["description"]
    assert "degrees" in schema["$defs"]["StartPose"]["properties"]["yaw"]["description"]
    parse_mission("name: m\nstart: {x: 1, y: 2, yaw: 90}\nsteps:\n  - explore:\n", "m.yaml")
    with pytest.raises(MissionError, match="start.yaw"):
        parse_mission("name: m\nstart: {x: 1, y: 2, yaw: 400}\nsteps:\n  - explore:\n", "m.yaml")
