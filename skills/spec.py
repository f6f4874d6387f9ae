"""A skill's one declaration: `SkillSpec`, everything the rest of the system knows about a step.

A skill module declares its mission step once, and registers it (`skills.registry.register`):

    NAVIGATE_TO = register(SkillSpec(
        name="navigate_to", params=NavigateToParams, build=_build, timeout=180.0,
        recoveries=_recoveries, reads=(), writes=(keys.RECEPTACLE_CLUSTER, ...),
        clears=(keys.OBJECT_CLUSTER, ...), goal=lambda p: {"target": p.target, "avoid": p.avoid},
        from_task=lambda task: {"target": task.place, "avoid": task.avoid} if task.place else None))

From the registry of specs the executive builds the mission model (one entry per step name,
validated by `params`), `geff validate`'s order check (a step's `reads` must have been written
by an earlier step and not cleared since), `geff schema`, `geff tree`, the default timeouts, the
natural-language parser's steps (`from_task`) and the simulator judge's goal (`goal`). Nothing
else lists the steps.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any, Callable, Mapping

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field

Text = Annotated[str, Field(min_length=1, max_length=200, pattern=r"\S")]
"""A mission text: 1-200 characters, not only spaces."""

ONE_OR_MANY = "x-geff-one-or-many"
"""JSON-schema marker of a `TextList` (the schema then also accepts a single text)."""
MIN_TIMEOUT_S = 0.1
"""Shortest budget a step may have, s: less than a tick is not a budget."""


def one_or_many(value: Any) -> Any:
    """A single text where a list is expected becomes a one-item list (`until: kitchen`)."""
    return [value] if isinstance(value, str) else value


TextList = Annotated[list[Text], BeforeValidator(one_or_many), Field(json_schema_extra={ONE_OR_MANY: True})]
"""A list of texts, or a single text for a one-item list (`avoid: lawn`)."""


class StepParams(BaseModel):
    """Keys every step accepts. A skill's params model derives from it and adds its own.

    Strict like the rest of a mission: `retries: true` or `timeout: "10"` is an error, and NaN
    or inf is refused as such."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)

    retries: int | None = Field(None, ge=0, le=20, description="extra attempts after a failure")
    timeout: float | None = Field(None, ge=MIN_TIMEOUT_S, le=86_400, description="budget per attempt, s")


Build = Callable[[Any, Any], Any]
"""(params model instance, skills.context.RobotContext) -> py_trees Behaviour."""
Recoveries = Callable[[Any, Any], list[Any]]
"""(params, ctx) -> recovery behaviours, mildest first (bounded by their number)."""


@dataclass(frozen=True)
class SkillSpec:
    """One mission step.

    name: the step's key in mission files. params: its pydantic model (a `StepParams`).
    build: makes the skill's behaviour. timeout: default budget per attempt, s (a mission's
    `timeouts:` overrides it by name). recoveries: the escalating recoveries (none: a failure
    is final for the attempt). reads / writes / clears: blackboard keys (skills.keys) the step
    needs from earlier steps, provides to later ones, and makes stale (the base moved away from
    a located object). goal: what the step asks, as fields of the simulator judge's goal
    (`sim.judge.Goal`: target, object, within, part, grasp, avoid, face). from_task: the step's
    params for a parsed natural-language task (an object with intent, place, receptacle,
    object_text, part, avoid), or None when the parser should not produce this step.
    summary: one line for `geff schema` and the docs. owns_timeout: the skill spends its budget
    itself (explore: its `timeout` is how long to explore), so the tree hands it the budget and
    adds no timeout of its own above it. prepare: steps the tree runs first, in order, with no
    params, when this one's `reads` are missing (an object-level grasp measures the object with
    `wrist_multiview`, unless the mission did, and gets its plan from `part_query` without a
    part).
    """

    name: str
    params: type[StepParams]
    build: Build
    timeout: float = 60.0
    recoveries: Recoveries | None = None
    reads: tuple[str, ...] = ()
    writes: tuple[str, ...] = ()
    clears: tuple[str, ...] = ()
    goal: Callable[[Any], Mapping[str, Any]] | None = None
    from_task: Callable[[Any], Mapping[str, Any] | None] | None = None
    summary: str = ""
    owns_timeout: bool = False
    prepare: tuple[str, ...] = ()

    @property
    def params_optional(self) -> bool:
        """True when `- name:` alone is a valid step (every key has a default)."""
        return all(not f.is_required() for f in self.params.model_fields.values())
