"""Steps the simulated-robot skill tests share (`geff_robot`, `tick_until` fixtures)."""

from __future__ import annotations

import pytest
from py_trees.common import Status

AT_THE_WORKBENCH = pytest.mark.geff_start(3.7, 1.2, 0)  # facing the workbench; a screwdriver on it


def screwdriver_grasp_planned(robot, tick_until) -> None:
    """Search the lab's workbench for the screwdriver, view it from the wrist, plan the grip."""
    from skills.part_query import PartQuery
    from skills.search_object import SearchObject
    from skills.wrist_multiview import WristMultiview

    assert tick_until(SearchObject(robot.ctx, "screwdriver", within="workbench"), robot, timeout=20.0) == Status.SUCCESS
    assert tick_until(WristMultiview(robot.ctx, views=3), robot, timeout=30.0) == Status.SUCCESS
    assert tick_until(PartQuery(robot.ctx, "grip"), robot, timeout=20.0) == Status.SUCCESS
