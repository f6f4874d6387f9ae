"""Where the arm should work on a receptacle, and what avoided ground costs the base planner."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from motion.planners import WORK_HEIGHTS, reach_targets, surface_points
from perception.types import Cluster
from skills.context import SkillConfig
from skills.navigate_to import NavigateTo


def _cluster(points: np.ndarray) -> Cluster:
    lo, hi = points.min(axis=0), points.max(axis=0)
    return Cluster(points.mean(axis=0), hi - lo, lo, hi, len(points), 0.9, "thing", points)


def _box_surface(x0, x1, y0, y1, z0, z1, step=0.04):
    """Points on the top and the four sides of an axis-aligned box."""
    xs, ys, zs = np.arange(x0, x1 + 1e-9, step), np.arange(y0, y1 + 1e-9, step), np.arange(z0, z1 + 1e-9, step)
    top = [(x, y, z1) for x in xs for y in ys]
    sides = [(x, y, z) for z in zs for x in xs for y in (y0, y1)] + [
        (x, y, z) for z in zs for y in ys for x in (x0, x1)
    ]
    return np.array(top + sides)


def _car() -> Cluster:
    """A car along x: a trunk (x 3.9..5.2, top 0.75 m), a cabin above the middle to 1.31 m."""
    trunk = _box_surface(3.9, 5.2, 5.5, 7.3, 0.25, 0.75)
    body = _box_surface(5.2, 8.1, 5.5, 7.3, 0.25, 0.75)
    cabin = _box_surface(5.2, 7.1, 5.6, 7.2, 0.75, 1.31)
    return _cluster(np.vstack([trunk, body, cabin]))


def test_a_cars_workable_surfaces_are_its_trunk_and_bonnet_not_its_side_or_roof():
    tops = surface_points(_car())
    assert len(tops) > 0
    assert np.all(tops[:, 2] <= WORK_HEIGHTS[1])
    assert np.allclose(tops[:, 2], 0.75, atol=0.01)  # only tops at the trunk's height ...
    under_cabin = (tops[:, 0] > 5.25) & (tops[:, 0] < 7.05) & (tops[:, 1] > 5.65) & (tops[:, 1] < 7.15)
    assert not np.any(under_cabin)  # ... none under the roof


def test_reach_targets_start_on_the_near_edge_of_the_trunk_for_a_robot_beside_the_car():
    targets = reach_targets(_car(), (3.0, 5.0))
    first = targets[0]
    assert first[0] < 5.2 and first[2] == np.float64(0.75)  # on the trunk, not the cabin's side
    assert len(targets) > 1 and np.all(targets[:, 2] <= WORK_HEIGHTS[1])


@settings(max_examples=30, deadline=None)
@given(st.floats(0.4, 1.1), st.floats(-3, 3), st.floats(-3, 3))
def test_a_tables_reach_targets_lie_on_its_top(height, rx, ry):
    table = _cluster(_box_surface(0.0, 0.8, 0.0, 0.6, 0.0, height))
    targets = reach_targets(table, (rx, ry))
    assert np.allclose(targets[:, 2], height, atol=1e-9)
    assert np.all((targets[:, 0] >= -1e-9) & (targets[:, 0] <= 0.8 + 1e-9))


def test_avoided_texts_cost_a_lot_but_are_not_lethal_while_people_are():
    config = SkillConfig()

    class Ctx:
        pass

    ctx = Ctx()
    ctx.config = config
    node = NavigateTo(ctx, "car trunk", avoid=["lawn"])  # type: ignore[arg-type]
    assert math.isfinite(node.affordances["lawn"]) and node.affordances["lawn"] == config.avoid_cost >= 10
    assert math.isinf(node.affordances["person"])
