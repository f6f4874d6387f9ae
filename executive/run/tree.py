"""Mission -> py_trees tree.

    Mission 'NAME'                      Sequence, no memory: the guard is re-checked every tick
    ├── SafetyGuard                     e-stop, driver faults, battery, perception reachable
    └── MissionTimeout                  ClockTimeout(timeouts.mission)
        └── Steps                       Sequence with memory: one step after the other
            ├── 1 explore               skills.recoveries.RecoveryNode(skill, recoveries, retries)
            │   ├── Explore             the skill (skills.registry.make_skill), its own budget
            │   └── explore:LookLeft …  its recoveries, mildest first
            └── 2 navigate_to           RecoveryNode(...)
                ├── Timeout(180s)       ClockTimeout per attempt
                │   └── NavigateTo
                └── Replan, …

Each step has one retry layer, its `RecoveryNode`: `retries` (the step's, else the mission's,
else one after each recovery) bounds the attempts, and the recoveries run between them. Skills
come from `skills.registry.make_skill(step_name, params, ctx)` and their recoveries from
`make_recoveries`; tests may pass their own `make_step` (a placeholder factory; recoveries then
only from their own `make_recoveries`) to test the structure alone. The guard comes from
`skills.guards.SafetyGuard`; tests may pass `guard=` likewise. What the tree does around a step
comes from its spec (`skills.spec.SkillSpec`): a skill that `owns_timeout` (explore) gets the
step's budget as its own and no second timeout above it; a step with `prepare` (grasp) whose
`reads` no earlier step wrote gets that step run first (an object-level grasp is planned by a
part query without a part).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import py_trees
from py_trees.common import Status

from executive.missions.model import Mission, step_name, step_params
from skills.recoveries import RecoveryNode
from skills.timing import ClockTimeout

MakeStep = Callable[[str, Mapping[str, Any], Any], py_trees.behaviour.Behaviour]
MakeRecoveries = Callable[[str, Mapping[str, Any], Any], list[py_trees.behaviour.Behaviour]]


def skill_params(mission: Mission, step: Any) -> dict[str, Any]:
    """The keys handed to the skill factory: the step's own, minus the executive's wrappers
    (`retries`; `timeout` unless the skill owns its budget, which then gets the step's). The
    perception service adds its canonical negatives (perception.query.negatives) itself."""
    from skills.registry import spec_of

    name = step_name(step)
    params = step_params(step).model_dump(mode="json", exclude_none=True)
    params.pop("retries", None)
    if spec_of(name).owns_timeout:
        params["timeout"] = mission.timeout_for(step)
    else:
        params.pop("timeout", None)
    return params


@dataclass
class StepNode:
    """One mission step in the tree: `node` is its outermost wrapper (its RecoveryNode)."""

    index: int
    name: str
    params: dict[str, Any]
    node: py_trees.behaviour.Behaviour

    @property
    def label(self) -> str:
        return f"{self.index + 1} {self.name}"


@dataclass
class MissionTree:
    """The built tree, with handles on its steps for the runner's progress and report."""

    root: py_trees.behaviour.Behaviour
    steps: list[StepNode] = field(default_factory=list)
    guard: py_trees.behaviour.Behaviour | None = None

    def size(self) -> int:
        return sum(1 for _ in self.root.iterate())

    def current_step(self) -> StepNode | None:
        for step in self.steps:
            if step.node.status == Status.RUNNING:
                return step
        return None


#: Names of the steps a grasp prepares, in the tree.
_GRASP_PREPARED = {"wrist_multiview": "ObjectViews", "part_query": "ObjectGraspPlan"}


def _prepared(
    name: str, behaviour: py_trees.behaviour.Behaviour, prepare: tuple[str, ...], make: MakeStep, ctx: Any
) -> py_trees.behaviour.Behaviour:
    """Run steps `prepare` (no params) before `behaviour`: an object-level grasp (no part named)
    first measures the object with the wrist camera (unless the mission did), then is planned at
    the object by a part query without a part, the paper's object-level open-push-close. The
    mission file stays as the user wrote it."""
    first = []
    for prepared in prepare:
        node = make(prepared, {}, ctx)
        node.name = _GRASP_PREPARED.get(prepared, prepared) if name == "grasp" else f"{prepared}(for {name})"
        first.append(node)
    label = "ObjectLevelGrasp" if name == "grasp" else f"Prepared {name}"
    return py_trees.composites.Sequence(label, memory=True, children=[*first, behaviour])


def _default_make_step(step: str, params: Mapping[str, Any], ctx: Any) -> py_trees.behaviour.Behaviour:
    from skills.registry import make_skill

    return make_skill(step, params, ctx)


def _default_make_recoveries(step: str, params: Mapping[str, Any], ctx: Any) -> list[py_trees.behaviour.Behaviour]:
    from skills.registry import make_recoveries

    return make_recoveries(step, params, ctx)


def _no_recoveries(step: str, params: Mapping[str, Any], ctx: Any) -> list[py_trees.behaviour.Behaviour]:
    return []


def _default_guard(ctx: Any) -> py_trees.behaviour.Behaviour:
    from skills.guards import SafetyGuard

    return SafetyGuard(ctx)


def build_tree(
    mission: Mission,
    ctx: Any,
    clock: Any | None = None,
    make_step: MakeStep | None = None,
    guard: Callable[[Any], py_trees.behaviour.Behaviour] | None = None,
    make_recoveries: MakeRecoveries | None = None,
) -> MissionTree:
    """The mission's tree. `ctx` is a `skills.context.RobotContext` (its clock times the
    timeouts unless `clock` is given); `make_step` / `guard` / `make_recoveries` replace the
    skills' factories (a `make_step` alone: steps without recoveries)."""
    from skills.registry import plan_steps, spec_of

    make = make_step or _default_make_step
    recover = make_recoveries or (_default_make_recoveries if make_step is None else _no_recoveries)
    clock = clock if clock is not None else ctx.clock
    steps: list[StepNode] = []
    plans = plan_steps(mission.step_names())
    for index, (step, plan) in enumerate(zip(mission.steps, plans)):
        name = step_name(step)
        spec = spec_of(name)
        params = skill_params(mission, step)
        behaviour = make(name, params, ctx)
        if plan.prepare:
            behaviour = _prepared(name, behaviour, plan.prepare, make, ctx)
        budget = mission.timeout_for(step)
        if not spec.owns_timeout:
            behaviour = ClockTimeout(behaviour, budget, clock, name=f"Timeout({budget:g}s)")
        recoveries = recover(name, params, ctx)
        node = RecoveryNode(f"{index + 1} {name}", behaviour, recoveries, retries=mission.retries_for(step))
        steps.append(StepNode(index, name, params, node))
    sequence = py_trees.composites.Sequence("Steps", memory=True, children=[s.node for s in steps])
    timed_mission = ClockTimeout(sequence, mission.timeouts.mission, clock, name="MissionTimeout")
    guard_node = (guard or _default_guard)(ctx)
    root = py_trees.composites.Sequence(f"Mission '{mission.name}'", memory=False, children=[guard_node, timed_mission])
    return MissionTree(root=root, steps=steps, guard=guard_node)


# -- display ---------------------------------------------------------------------------------


class _DisplayOnly:
    """Stands in for drivers and services when a tree is built only to be drawn."""

    def __init__(self, what: str) -> None:
        self._what = what

    def __getattr__(self, name: str) -> Any:
        raise RuntimeError(f"{self._what}.{name}: this tree was built for display only")


def display_context() -> Any:
    """A `RobotContext` whose devices refuse to be used: enough to construct the skills."""
    from drivers.clock import SimClock
    from skills.context import RobotContext

    return RobotContext(
        base=_DisplayOnly("base"),
        arm=_DisplayOnly("arm"),  # type: ignore[arg-type]
        head_camera=_DisplayOnly("head_camera"),  # type: ignore[arg-type]
        perception=_DisplayOnly("perception"),  # type: ignore[arg-type]
        clock=SimClock(),
        wrist_camera=_DisplayOnly("wrist_camera"),
    )  # type: ignore[arg-type]


def tree_to_dot(root: py_trees.behaviour.Behaviour) -> str:
    """Graphviz dot text of the tree, names quoted (executive.reports.tree_picture.tree_to_dot)."""
    from executive.reports.tree_picture import tree_to_dot as dot

    return dot(root, show_status=False)


def write_tree_pictures(root: py_trees.behaviour.Behaviour, stem: str) -> tuple[str, str]:
    """Write STEM.dot and STEM.svg; returns their paths. SVG through graphviz when installed,
    else drawn with matplotlib (executive.reports.tree_picture)."""
    from executive.reports.tree_picture import dot_to_svg, draw_tree_svg
    from executive.reports.tree_picture import tree_to_dot as dot

    dot_path, svg_path = f"{stem}.dot", f"{stem}.svg"
    text = dot(root)
    with open(dot_path, "w", encoding="utf-8") as f:
        f.write(text)
    svg = dot_to_svg(text)
    if svg is None:  # graphviz's `dot` binary is optional
        draw_tree_svg(root, svg_path)
    else:
        with open(svg_path, "wb") as f:
            f.write(svg)
    return dot_path, svg_path


def render_tree(mission: Mission, fmt: str, out: str | None = None) -> tuple[str | None, str | None]:
    """For `geff tree`: (text to print or None, a note for stderr or None)."""
    tree = build_tree(mission, display_context())
    if fmt == "ascii":
        text = py_trees.display.unicode_tree(tree.root)
    elif fmt == "dot":
        text = tree_to_dot(tree.root)
    else:
        stem = (out or f"{mission.name}.svg").removesuffix(".svg")
        dot_path, svg_path = write_tree_pictures(tree.root, stem)
        return None, f"wrote {svg_path} (and {dot_path})"
    if out:
        with open(out, "w", encoding="utf-8") as f:
            f.write(text + "\n")
        return None, f"wrote {out}"
    return text, None
