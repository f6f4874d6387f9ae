"""The registry of skill specs, and the factory the executive's tree builder calls.

    register(SkillSpec(...)) -> SkillSpec                                # a skill module declares its step
    specs() -> dict[name, SkillSpec]                                     # built-ins, entry points, plugins
    load_plugins(["my_package.skills"])                                  # a mission's `plugins:`
    make_skill(step_name, params, ctx) -> py_trees.behaviour.Behaviour   # the bare skill
    make_recoveries(step_name, params, ctx) -> list[Behaviour]          # escalating, bounded
    make_step(step_name, params, ctx) -> Behaviour                      # skill + recoveries

Where specs come from: the six built-in skills' modules (imported on first use, in the order of
the paper's pipeline); every module named by an installed package's `geff.skills` entry point
(`[project.entry-points."geff.skills"] face_target = "my_package.face_target"`); and modules a
mission names under `plugins:`. Importing such a module registers its specs.

`params` may be a mapping (checked against the spec's params model: `StepError` names the step
and key) or an instance of that model. The step names and keys of the built-ins are the stable
mission contract (DESIGN.md).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from importlib.metadata import entry_points
from typing import Any, Mapping

import py_trees
from pydantic import ValidationError

from skills.context import RobotContext
from skills.spec import SkillSpec, StepParams

ENTRY_POINT_GROUP = "geff.skills"
BUILTIN_MODULES = (
    "skills.explore",
    "skills.navigate_to",
    "skills.search_object",
    "skills.wrist_multiview",
    "skills.part_query",
    "skills.grasp",
)
BUILTIN_STEPS = tuple(module.rsplit(".", 1)[-1] for module in BUILTIN_MODULES)
"""The built-in steps, in pipeline order (each built-in module registers the step it is named for)."""


class StepError(ValueError):
    """A mission step the skills cannot build: the message names the step and the key."""


class PluginError(ImportError):
    """A skill plugin module could not be imported; says which and why."""


_REGISTRY: dict[str, SkillSpec] = {}
_version = 0  # bumped on every registration: the executive rebuilds its mission model then


def register(spec: SkillSpec) -> SkillSpec:
    """Add (or replace) the step `spec.name`. Returns the spec, for `NAME = register(...)`."""
    global _version
    if not spec.name.isidentifier() or spec.name != spec.name.lower():
        raise ValueError(f"skill name {spec.name!r} must be a lower-case identifier (e.g. 'face_target')")
    if not (isinstance(spec.params, type) and issubclass(spec.params, StepParams)):
        raise TypeError(f"skill {spec.name!r}: params must be a skills.spec.StepParams subclass")
    _REGISTRY[spec.name] = spec
    _version += 1
    return spec


_builtins_loaded = False


def _load_builtins() -> None:
    """Import the built-in skills (they register themselves) and the entry points, once."""
    global _builtins_loaded
    if _builtins_loaded:
        return
    _builtins_loaded = True
    for module in BUILTIN_MODULES:
        importlib.import_module(module)
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        try:
            ep.load()
        except Exception as error:  # a broken plugin package must say so, not break every run
            raise PluginError(
                f"skill plugin {ep.name!r} ({ep.value}) from entry point "
                f"'{ENTRY_POINT_GROUP}' failed to load: {type(error).__name__}: {error}"
            ) from error


def load_plugins(modules: list[str] | tuple[str, ...]) -> list[str]:
    """Import each module (a mission's `plugins:`), registering its skills. Returns the step
    names that appeared. PluginError names the module that failed and why."""
    _load_builtins()
    before = set(_REGISTRY)
    for module in modules:
        try:
            importlib.import_module(module)
        except Exception as error:
            raise PluginError(f"plugin {module!r} failed to import: {type(error).__name__}: {error}") from error
    return sorted(set(_REGISTRY) - before)


def specs() -> dict[str, SkillSpec]:
    """Every registered step, built-ins first in pipeline order, then the others as registered.

    The order is fixed here, not by import order: a module that imports `skills.grasp` before
    the registry is first asked registers grasp first, and the parser's steps (`from_task`, in
    this order) would then put grasp before the search that locates its object."""
    _load_builtins()
    ordered = {name: _REGISTRY[name] for name in BUILTIN_STEPS if name in _REGISTRY}
    ordered.update(_REGISTRY)  # keeps the built-ins' places; the others follow as registered
    return ordered


def registry_version() -> int:
    """Changes whenever a spec is registered (the mission model is rebuilt then)."""
    _load_builtins()
    return _version


def step_names() -> list[str]:
    """Registered step names, sorted."""
    return sorted(specs())


def spec_of(step_name: str) -> SkillSpec:
    found = specs().get(step_name)
    if found is None:
        raise StepError(f"unknown step {step_name!r}; known: {', '.join(step_names())}")
    return found


def _params(spec: SkillSpec, params: Mapping[str, Any] | StepParams | None) -> StepParams:
    if isinstance(params, spec.params):
        return params
    try:
        return spec.params.model_validate(dict(params or {}))
    except ValidationError as error:
        first = error.errors()[0]
        key = ".".join(str(p) for p in first["loc"]) or "(params)"
        if first["type"] == "extra_forbidden":
            allowed = ", ".join(sorted(k for k in spec.params.model_fields if k not in ("retries", "timeout")))
            raise StepError(f"step {spec.name!r}: unknown key {key!r}; allowed: {allowed}") from None
        raise StepError(f"step {spec.name!r}: key {key!r}: {first['msg']}") from None


def make_skill(
    step_name: str, params: Mapping[str, Any] | StepParams | None, ctx: RobotContext
) -> py_trees.behaviour.Behaviour:
    """The bare skill for one mission step."""
    spec = spec_of(step_name)
    checked = _params(spec, params)
    try:
        return spec.build(checked, ctx)
    except StepError:
        raise
    except (TypeError, ValueError) as error:
        raise StepError(f"step {step_name!r}: {error}") from error


def make_recoveries(
    step_name: str, params: Mapping[str, Any] | StepParams | None, ctx: RobotContext
) -> list[py_trees.behaviour.Behaviour]:
    """The step's recovery chain, mildest first (may be empty)."""
    spec = spec_of(step_name)
    return spec.recoveries(_params(spec, params), ctx) if spec.recoveries else []


def make_step(
    step_name: str, params: Mapping[str, Any] | StepParams | None, ctx: RobotContext, recover: bool = True
) -> py_trees.behaviour.Behaviour:
    """The skill wrapped in its recoveries (when `recover`)."""
    from skills.recoveries import with_recoveries

    skill = make_skill(step_name, params, ctx)
    return with_recoveries(skill, make_recoveries(step_name, params, ctx) if recover else [])


@dataclass(frozen=True)
class StepPlan:
    """One step of a sequence as the blackboard sees it: the steps run first for it (of its
    spec's `prepare`, when its own `reads` are missing: each in order, except one whose
    `writes` are all current already), and the keys still missing (none when the order works;
    with `prepared_missing`, they are the prepared steps')."""

    name: str
    prepare: tuple[str, ...]
    missing: tuple[str, ...]
    prepared_missing: bool = False


def plan_steps(names: list[str]) -> list[StepPlan]:
    """Walk step names with the set of current blackboard keys: a step needs its `reads` (or,
    with `prepare`, that step's reads, and the prepared step then runs first); afterwards its
    `clears` go stale and its `writes` become current. The one walk that the order check
    (`geff validate`) and the tree builder both use."""
    all_specs = specs()
    current: set[str] = set()
    out: list[StepPlan] = []
    for name in names:
        spec = all_specs[name]
        missing = tuple(k for k in spec.reads if k not in current)
        plan = StepPlan(name, (), missing)
        if missing and spec.prepare:
            run: list[str] = []
            prepared_missing: tuple[str, ...] = ()
            for prepare in spec.prepare:
                prepared = all_specs[prepare]
                if prepared.writes and all(k in current for k in prepared.writes):
                    continue  # done already (the mission's own wrist_multiview)
                prepared_missing = tuple(k for k in prepared.reads if k not in current)
                if prepared_missing:
                    break
                run.append(prepare)
                current = (current - set(prepared.clears)) | set(prepared.writes)
            plan = StepPlan(name, tuple(run), prepared_missing, bool(prepared_missing))
        out.append(plan)
        current = (current - set(spec.clears)) | set(spec.writes)
    return out
