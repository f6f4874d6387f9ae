"""The built-in steps' factories and recovery chains (registered in skills.registry).

Each factory reads the step's keys, checks their types, and builds the skill; each recovery
chain is ordered mildest first (Nav2's escalation), and bounded by its length.
"""

from __future__ import annotations

from typing import Any, Mapping

import py_trees

from skills.context import RobotContext
from skills.registry import StepError, register_skill


def _text(params: Mapping[str, Any], key: str, step: str, required: bool = True) -> str | None:
    value = params.get(key)
    if value is None:
        if required:
            raise StepError(f"step {step!r}: key {key!r} is required (a text)")
        return None
    if not isinstance(value, str) or not value.strip():
        raise StepError(f"step {step!r}: key {key!r} must be a non-empty text, got {value!r}")
    return value.strip()


def _texts(params: Mapping[str, Any], key: str, step: str) -> list[str]:
    value = params.get(key)
    if value is None:
        return []
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) and v.strip() for v in value):
        raise StepError(f"step {step!r}: key {key!r} must be a text or a list of texts, got {value!r}")
    return [v.strip() for v in value]


def _number(params: Mapping[str, Any], key: str, step: str, default: float, low: float, high: float) -> float:
    value = params.get(key, default)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not low <= float(value) <= high:
        raise StepError(f"step {step!r}: key {key!r} must be a number in [{low:g}, {high:g}], got {value!r}")
    return float(value)


@register_skill(
    "explore",
    keys={"until", "timeout", "negatives"},
    recoveries=lambda params, ctx: _look_around(ctx, "explore"),
)
def _explore(params: Mapping[str, Any], ctx: RobotContext) -> py_trees.behaviour.Behaviour:
    from skills.explore import Explore

    return Explore(
        ctx,
        until=_texts(params, "until", "explore"),
        timeout=_number(params, "timeout", "explore", 120.0, 1.0, 36000.0),
        negatives=_texts(params, "negatives", "explore"),
    )


def _navigate_recoveries(params: Mapping[str, Any], ctx: RobotContext) -> list[py_trees.behaviour.Behaviour]:
    from skills.explore import Explore
    from skills.recoveries import BackUp, RefreshMap

    target = _text(params, "target", "navigate_to")
    return [
        RefreshMap(ctx, name="Replan"),
        BackUp(ctx, distance=0.3, name="BackUpAndRetry"),
        Explore(ctx, until=[target] if target else [], timeout=30.0, name="ReExplore"),
    ]


@register_skill("navigate_to", keys={"target", "avoid", "negatives"}, recoveries=_navigate_recoveries)
def _navigate_to(params: Mapping[str, Any], ctx: RobotContext) -> py_trees.behaviour.Behaviour:
    from skills.navigate_to import NavigateTo

    return NavigateTo(
        ctx,
        target=_text(params, "target", "navigate_to"),  # type: ignore[arg-type]
        avoid=_texts(params, "avoid", "navigate_to"),
        negatives=_texts(params, "negatives", "navigate_to"),
    )


def _look_around(ctx: RobotContext, step: str) -> list[py_trees.behaviour.Behaviour]:
    from skills.recoveries import LookAround

    return [LookAround(ctx, angle=1.2, name=f"{step}:LookLeft"), LookAround(ctx, angle=-2.4, name=f"{step}:LookRight")]


def _search_recoveries(params: Mapping[str, Any], ctx: RobotContext) -> list[py_trees.behaviour.Behaviour]:
    from skills.recoveries import BackUp

    seq = py_trees.composites.Sequence(
        "search_object:OtherViewpoint",
        memory=True,
        children=[BackUp(ctx, distance=0.3, name="search_object:BackUp")] + _look_around(ctx, "search_object")[:1],
    )
    return [seq]


@register_skill("search_object", keys={"object", "within", "negatives"}, recoveries=_search_recoveries)
def _search_object(params: Mapping[str, Any], ctx: RobotContext) -> py_trees.behaviour.Behaviour:
    from skills.search_object import SearchObject

    return SearchObject(
        ctx,
        object_text=_text(params, "object", "search_object"),  # type: ignore[arg-type]
        within=_text(params, "within", "search_object", required=False),
        negatives=_texts(params, "negatives", "search_object"),
    )


@register_skill("wrist_multiview", keys={"views"})
def _wrist_multiview(params: Mapping[str, Any], ctx: RobotContext) -> py_trees.behaviour.Behaviour:
    from skills.wrist_multiview import WristMultiview

    views = params.get("views", 3)
    if isinstance(views, bool) or not isinstance(views, int) or not 1 <= views <= 12:
        raise StepError(f"step 'wrist_multiview': key 'views' must be an integer in [1, 12], got {views!r}")
    return WristMultiview(ctx, views=views)


@register_skill("part_query", keys={"part", "negatives"})
def _part_query(params: Mapping[str, Any], ctx: RobotContext) -> py_trees.behaviour.Behaviour:
    from skills.part_query import PartQuery

    return PartQuery(
        ctx,
        part=_text(params, "part", "part_query", required=False),
        negatives=_texts(params, "negatives", "part_query"),
    )


def _grasp_recoveries(params: Mapping[str, Any], ctx: RobotContext) -> list[py_trees.behaviour.Behaviour]:
    from skills.grasp import Regrasp

    return [Regrasp(ctx, name="Regrasp1"), Regrasp(ctx, name="Regrasp2")]


@register_skill("grasp", keys={"method"}, recoveries=_grasp_recoveries)
def _grasp(params: Mapping[str, Any], ctx: RobotContext) -> py_trees.behaviour.Behaviour:
    from skills.grasp import OpenPushCloseGrasp

    method = params.get("method", "open_push_close")
    if method != "open_push_close":
        raise StepError(f"step 'grasp': key 'method' must be 'open_push_close', got {method!r}")
    return OpenPushCloseGrasp(ctx)
