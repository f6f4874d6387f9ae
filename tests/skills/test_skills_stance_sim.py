"""The stance on the simulated robot: the body rises and sinks through the B1's wire format,
the physics follows, and what the skills believe of the arm stays what the simulator has."""

from __future__ import annotations

import numpy as np
import pytest
from py_trees.common import Status

from skills.actions import DriveTo, Joints, Stand
from skills.actions.arm_to import ArmTo


def _tcp_belief(robot) -> np.ndarray:
    from motion.z1_kinematics import Z1Kinematics

    ctx = robot.ctx
    return (ctx.T_map_base() @ ctx.T_base_arm @ Z1Kinematics().fk(ctx.arm.q()))[:3, 3]


@pytest.mark.parametrize("height", [0.16, -0.16])
def test_a_stance_moves_the_simulated_body_and_the_arm_goes_with_it(geff_robot, tick_until, height):
    before = geff_robot.truth.tcp_pose()[:3, 3].copy()
    assert tick_until(Stand(geff_robot.ctx, height), geff_robot, timeout=5.0) == Status.SUCCESS
    geff_robot.step(0.2)
    after = geff_robot.truth.tcp_pose()[:3, 3]
    assert after[2] - before[2] == pytest.approx(height, abs=0.005)  # physics, not only the report
    np.testing.assert_allclose(_tcp_belief(geff_robot), after, atol=0.005)


def test_a_raised_body_stays_raised_while_the_arm_works_and_walking_lowers_it(geff_robot, tick_until):
    ctx = geff_robot.ctx
    assert tick_until(Stand(ctx, 0.16), geff_robot, timeout=5.0) == Status.SUCCESS
    move = ArmTo(ctx, Joints([0.3, 0.8, -0.8, 0.0, 0.0, 0.0]))
    assert tick_until(move, geff_robot, timeout=15.0) == Status.SUCCESS, move.failure_reason
    assert ctx.base.body_height() == pytest.approx(0.16, abs=0.005)  # the arm's stop kept the stance
    np.testing.assert_allclose(_tcp_belief(geff_robot), geff_robot.truth.tcp_pose()[:3, 3], atol=0.005)
    x, y, _ = geff_robot.truth.base_pose()
    drive = DriveTo(ctx, (x - 0.5, y, None), tolerance=0.2)
    tick_until(drive, geff_robot, timeout=20.0)
    assert ctx.base.body_height() == pytest.approx(0.0, abs=0.005)


def test_a_body_under_a_table_top_stops_at_it_and_settles_off_it(tick_until):
    from executive.testing import build_mock_robot

    # the kitchen's dining table: top 0.72-0.75 m over x 7.55-8.45; the body's nose 0.2 m under it
    robot = build_mock_robot("kitchen", start=(7.25, 4.0, 0.0))
    stand = Stand(robot.ctx, 0.16)
    assert tick_until(stand, robot, timeout=6.0) == Status.SUCCESS and stand.blocked
    robot.step(0.5)
    top = 0.58 + robot.harness.world.body_height() + 0.12  # the body box's top face, m
    assert 0.70 < top < 0.72 - 0.004  # it rose, met the top and came off it
    assert "dining_table" in robot.truth.collided_with("base")  # it did touch: the simulator saw it
    assert robot.ctx.base.body_height() == pytest.approx(robot.harness.world.body_height(), abs=0.002)
