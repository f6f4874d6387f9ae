"""Property on the simulated robot: after any script of ticks and pre-emptions, once a skill is
no longer ticked the next 2 ms control frames carry zero base velocity and no arm trajectory."""

from __future__ import annotations

import numpy as np
import py_trees
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from py_trees.common import Status

from executive.testing import build_mock_robot
from perception.types import Cluster
from skills import keys
from skills.navigate_to import NavigateTo
from skills.search_object import SearchObject
from skills.wrist_multiview import WristMultiview

CYCLE = 0.002


def _ball_cluster(robot) -> Cluster:
    c = robot.truth.object_pose("tennis_ball")[:3, 3]
    pts = c + np.random.default_rng(0).uniform(-0.03, 0.03, (40, 3))
    return Cluster(c, np.full(3, 0.06), c - 0.03, c + 0.03, 40, 0.9, "tennis ball", pts)


SKILLS = {
    "search_object": lambda ctx: SearchObject(ctx, "teddy bear", within="lab table", approach=False),
    "navigate_to": lambda ctx: NavigateTo(ctx, "workbench"),
    "wrist_multiview": lambda ctx: WristMultiview(ctx, views=2),
}


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    skill_name=st.sampled_from(sorted(SKILLS)),
    script=st.lists(st.one_of(st.integers(1, 25), st.just("cancel")), min_size=1, max_size=4),
)
def test_motion_stops_once_a_skill_is_not_ticked(skill_name, script):
    py_trees.blackboard.Blackboard.clear()
    robot = build_mock_robot("lab", start=(3.2, 3.0, 90))
    py_trees.blackboard.Blackboard.set(keys.OBJECT_CLUSTER, _ball_cluster(robot))
    skill = SKILLS[skill_name](robot.ctx)
    try:
        for step in script:
            if step == "cancel":
                skill.stop(Status.INVALID)
            else:
                for _ in range(step):
                    skill.tick_once()
                    if skill.status != Status.RUNNING:
                        break
                    robot.step(robot.ctx.config.tick_period)
        skill.stop(Status.INVALID)
        robot.step(CYCLE)
        cmd = robot.harness.base.last_command
        assert (cmd.velocity[0], cmd.velocity[1], cmd.yaw_speed) == (0.0, 0.0, 0.0)
        assert not robot.harness.arm.following
    finally:
        robot.harness.close()
        py_trees.blackboard.Blackboard.clear()
