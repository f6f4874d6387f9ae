"""`geff bench executive`: what the executive adds to a tick.

Builds the full mission tree of a six-step part-level mission (the real guard, the mission
timeout, every step's bounded retry and clock timeout, the skills' recovery nodes with their
recovery children) whose leaves are idle behaviours that stay RUNNING, so only the executive's
structure is measured, not the skills' work. Then a bare `py_trees` tree with the same number of
nodes and shape (stock sequences, pass-through decorators, idle leaves) in the same process. Both are ticked with the runner's
per-tick observer (status changes, plans, faults, pose) for the full tree, as in a real run.

Headline keys: `tick_us` (median per tick, full tree + runner observer), `tick_us_bare`.
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Any, Mapping

import numpy as np
import py_trees
from py_trees.common import Status

MISSION = """\
name: bench
steps:
  - explore: {until: kitchen counter}
  - navigate_to: {target: kitchen counter, avoid: lawn}
  - search_object: {object: mug, within: kitchen counter}
  - wrist_multiview: {views: 3}
  - part_query: {part: handle}
  - grasp:
"""


class _StandingBase:
    """A base that stands still and reports no fault (what the guard reads each tick)."""

    def set_velocity(self, vx: float, vy: float, wz: float) -> None: ...
    def stop(self) -> None: ...
    def commanded_velocity(self) -> tuple[float, float, float]:
        return (0.0, 0.0, 0.0)

    def set_body_height(self, dz: float) -> float:
        return 0.0

    def body_height(self) -> float:
        return 0.0

    def T_odom_base(self) -> np.ndarray:
        return np.eye(4)

    def fault(self) -> str | None:
        return None

    def battery_soc(self) -> float | None:
        return 90.0


class _StillArm:
    def q(self) -> np.ndarray:
        return np.zeros(6)

    def follow(self, trajectory: Any) -> None: ...
    def is_moving(self) -> bool:
        return False

    def hold(self) -> None: ...
    def set_gripper(self, q: float) -> None: ...
    def gripper(self) -> tuple[float, float]:
        return (0.0, 0.0)

    def fault(self) -> str | None:
        return None


class _Idle(py_trees.behaviour.Behaviour):
    def update(self) -> Status:
        return Status.RUNNING


def _idle_step(step: str, params: Mapping[str, Any], ctx: Any) -> py_trees.behaviour.Behaviour:
    """A step shaped like the skills' (a recovery node over the skill and its recoveries)."""
    from skills.recoveries import with_recoveries
    from skills.registry import make_recoveries

    n_recoveries = len(make_recoveries(step, params, ctx))
    return with_recoveries(_Idle(f"Idle:{step}"), [_Idle(f"Recovery{i}") for i in range(n_recoveries)])


def _session() -> Any:
    from drivers.clock import SimClock
    from skills.context import RobotContext

    class _Session:
        description = "bench"

        def __init__(self) -> None:
            self.ctx = RobotContext(
                base=_StandingBase(),
                arm=_StillArm(),
                head_camera=None,  # type: ignore[arg-type]
                perception=None,
                clock=SimClock(),
            )  # type: ignore[arg-type]

    return _Session()


def _bare_twin(node: py_trees.behaviour.Behaviour) -> py_trees.behaviour.Behaviour:
    """The same shape from stock py_trees parts: sequences for composites, pass-throughs for
    decorators, always-success for the guard and idle leaves, so the same path is ticked."""
    if isinstance(node, py_trees.decorators.Decorator):
        return py_trees.decorators.PassThrough(f"bare:{node.name}", _bare_twin(node.decorated))
    if node.children:
        memory = getattr(node, "memory", True)
        return py_trees.composites.Sequence(
            f"bare:{node.name}", memory=memory, children=[_bare_twin(c) for c in node.children]
        )
    if isinstance(node, _Idle):
        return _Idle(f"bare:{node.name}")
    return py_trees.behaviours.Success(f"bare:{node.name}")


def _time_ticks(tick: Any, n: int, repeats: int) -> list[float]:
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(n):
            tick()
        samples.append((time.perf_counter() - start) / n * 1e6)
    return samples


def main(argv: list[str]) -> dict[str, Any]:
    parser = argparse.ArgumentParser(prog="geff bench executive")
    parser.add_argument("--ticks", type=int, default=500, help="ticks per sample")
    parser.add_argument("--repeats", type=int, default=15, help="samples (the median is reported)")
    args = parser.parse_args(argv)

    from executive.missions.loader import parse_mission
    from executive.run.runlog import RunLog
    from executive.run.runner import _Observer
    from executive.run.tree import build_tree

    py_trees.blackboard.Blackboard.clear()
    mission = parse_mission(MISSION, "bench")
    session = _session()
    tree = build_tree(mission, session.ctx, make_step=_idle_step)
    tree.root.setup_with_descendants()
    observer = _Observer(tree, session, RunLog(None, now=session.ctx.clock.now))
    n_nodes = tree.size()

    def full_tick() -> None:
        tree.root.tick_once()
        observer.after_tick(session.ctx.clock.now())

    bare = _bare_twin(tree.root)
    assert sum(1 for _ in bare.iterate()) == n_nodes
    tree_only = _time_ticks(tree.root.tick_once, args.ticks, args.repeats)
    full = _time_ticks(full_tick, args.ticks, args.repeats)
    bare_samples = _time_ticks(bare.tick_once, args.ticks, args.repeats)
    assert tree.root.status == Status.RUNNING and bare.status == Status.RUNNING
    tick_us = statistics.median(full)
    tick_us_bare = statistics.median(bare_samples)
    return {
        "tick_us": round(tick_us, 2),
        "tick_us_bare": round(tick_us_bare, 2),
        "tick_us_tree_only": round(statistics.median(tree_only), 2),
        "overhead_ratio": round(tick_us / tick_us_bare, 2) if tick_us_bare > 0 else None,
        "nodes": n_nodes,
        "ticks_per_sample": args.ticks,
        "samples": args.repeats,
        "tick_budget_us_at_10hz": 100_000,
    }
