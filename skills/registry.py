"""From a mission step to a behaviour: the factory the executive's tree builder calls.

    make_skill(step_name, params, ctx) -> py_trees.behaviour.Behaviour   # the bare skill
    make_recoveries(step_name, params, ctx) -> list[Behaviour]          # escalating, bounded
    make_step(step_name, params, ctx) -> Behaviour                      # skill + recoveries

Step names and their keys are the stable mission contract (DESIGN.md): `explore` (`until`,
`timeout`), `navigate_to` (`target`, `avoid`), `search_object` (`object`, `within`),
`wrist_multiview` (`views`), `part_query` (`part`), `grasp` (`method: open_push_close`).
Unknown steps or keys, and values of the wrong type, raise `StepError` naming the step and key.

Users add their own steps with `@register_skill("name")` on a factory `(params, ctx) -> Behaviour`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Mapping

import py_trees

from skills.context import RobotContext

Factory = Callable[[Mapping[str, Any], RobotContext], py_trees.behaviour.Behaviour]
RecoveryFactory = Callable[[Mapping[str, Any], RobotContext], list[py_trees.behaviour.Behaviour]]


class StepError(ValueError):
    """A mission step the skills cannot build: the message names the step and the key."""


@dataclass(frozen=True)
class StepSpec:
    """A registered step: its factory, allowed keys, and recovery chain."""

    name: str
    factory: Factory
    keys: frozenset[str] | None  # None: the factory checks its own keys
    recoveries: RecoveryFactory | None = None


_REGISTRY: dict[str, StepSpec] = {}


def register_skill(name: str, keys: set[str] | None = None, recoveries: RecoveryFactory | None = None) -> Callable[[Factory], Factory]:
    """Decorator: make `factory` the builder of step `name` (replacing any earlier one)."""

    def decorate(factory: Factory) -> Factory:
        _REGISTRY[name] = StepSpec(name, factory, frozenset(keys) if keys is not None else None, recoveries)
        return factory

    return decorate


def step_names() -> list[str]:
    """Registered step names, sorted."""
    _load_builtin()
    return sorted(_REGISTRY)


def _spec(step_name: str, params: Mapping[str, Any] | None) -> tuple[StepSpec, Mapping[str, Any]]:
    _load_builtin()
    if step_name not in _REGISTRY:
        raise StepError(f"unknown step {step_name!r}; known: {', '.join(sorted(_REGISTRY))}")
    spec = _REGISTRY[step_name]
    params = dict(params or {})
    if spec.keys is not None:
        unknown = sorted(set(params) - spec.keys)
        if unknown:
            raise StepError(f"step {step_name!r}: unknown key {unknown[0]!r}; allowed: {', '.join(sorted(spec.keys))}")
    return spec, params


def make_skill(step_name: str, params: Mapping[str, Any] | None, ctx: RobotContext) -> py_trees.behaviour.Behaviour:
    """The bare skill for one mission step."""
    spec, params = _spec(step_name, params)
    try:
        return spec.factory(params, ctx)
    except StepError:
        raise
    except (TypeError, ValueError) as error:
        raise StepError(f"step {step_name!r}: {error}") from error


def make_recoveries(step_name: str, params: Mapping[str, Any] | None, ctx: RobotContext) -> list[py_trees.behaviour.Behaviour]:
    """The step's recovery chain, mildest first (may be empty)."""
    spec, params = _spec(step_name, params)
    return spec.recoveries(params, ctx) if spec.recoveries else []


def make_step(step_name: str, params: Mapping[str, Any] | None, ctx: RobotContext, recover: bool = True) -> py_trees.behaviour.Behaviour:
    """The skill wrapped in its recoveries (when `recover`)."""
    from skills.recoveries import with_recoveries

    skill = make_skill(step_name, params, ctx)
    return with_recoveries(skill, make_recoveries(step_name, params, ctx) if recover else [])


_loaded = False


def _load_builtin() -> None:
    """Import the built-in skills' factories (they register themselves) on first use."""
    global _loaded
    if _loaded:
        return
    _loaded = True
    import skills.factories  # noqa: F401
