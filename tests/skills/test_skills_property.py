"""Property: whatever the order of ticks, pre-emptions and faults, a skill that stops being
ticked (it finished, failed, or was pre-empted) leaves neither the base nor the arm moving."""

from __future__ import annotations

import py_trees
from hypothesis import given, settings
from hypothesis import strategies as st
from py_trees.common import Status
from skills_fakes import cluster_at, scene_context

from skills import keys
from skills.explore import Explore
from skills.grasp import OpenPushCloseGrasp, Regrasp
from skills.navigate_to import NavigateTo
from skills.part_query import PartQuery
from skills.recoveries import BackUp, LookAround
from skills.search_object import SearchObject
from skills.wrist_multiview import WristMultiview


def _world(ctx):
    bb = py_trees.blackboard.Blackboard
    bb.clear()
    ctx.perception.add("table", cluster_at(2.0, 1.0, 0.4, size=0.8, label="table"), visible_after=3)
    ctx.perception.add("mug", cluster_at(2.0, 1.0, 0.85, size=0.1, label="mug"), visible_after=6)
    ctx.perception.parts["handle"] = cluster_at(2.05, 1.0, 0.85, size=0.02)
    ctx.arm.object_q = -0.15  # the jaws stop 20 mm apart at the TCP: the fake plan's part
    bb.set(keys.RECEPTACLE_CLUSTER, cluster_at(2.0, 1.0, 0.4, size=0.8, label="table"))
    bb.set(keys.OBJECT_CLUSTER, cluster_at(2.0, 1.0, 0.85, size=0.1, label="mug"))
    PartQuery(ctx, "handle").tick_once()


SKILLS = {
    "explore": lambda ctx: Explore(ctx, until=["table"], timeout=30.0),
    "navigate_to": lambda ctx: NavigateTo(ctx, "table"),
    "search_object": lambda ctx: SearchObject(ctx, "mug", within="table"),
    "wrist_multiview": lambda ctx: WristMultiview(ctx, views=3),
    "grasp": lambda ctx: OpenPushCloseGrasp(ctx),
    "regrasp": lambda ctx: Regrasp(ctx),
    "back_up": lambda ctx: BackUp(ctx, 0.3),
    "look_around": lambda ctx: LookAround(ctx, 1.0),
}

actions = st.lists(
    st.one_of(
        st.tuples(st.just("tick"), st.integers(1, 40)),
        st.tuples(st.just("cancel"), st.just(0)),
        st.tuples(st.just("fault"), st.sampled_from(["base", "arm"])),
    ),
    min_size=1,
    max_size=8,
)


def _stopped(ctx) -> bool:
    return ctx.base.commanded_velocity() == (0.0, 0.0, 0.0) and not ctx.arm.is_moving()


@settings(max_examples=60, deadline=None)
@given(skill_name=st.sampled_from(sorted(SKILLS)), script=actions)
def test_no_skill_leaves_motion_running_once_it_is_not_ticked(skill_name, script):
    ctx, clock, _ = scene_context(frontiers=[(1.0, 0.5), (1.5, 1.5)])
    _world(ctx)
    skill = SKILLS[skill_name](ctx)
    for action, arg in script:
        if action == "tick":
            for _ in range(arg):
                skill.tick_once()
                ctx.base.advance(0.1)
                ctx.arm.advance(0.1)
                clock.advance(0.1)
                if skill.status != Status.RUNNING:
                    assert _stopped(ctx), f"{skill_name} ended {skill.status} with motion running"
                    break
        elif action == "cancel":
            skill.stop(Status.INVALID)
            assert _stopped(ctx), f"{skill_name} pre-empted with motion running"
        else:
            if arg == "base":
                ctx.base.fault_reason = "injected"
            else:
                ctx.arm.fault_reason = "injected"
    skill.stop(Status.INVALID)
    assert _stopped(ctx)
    py_trees.blackboard.Blackboard.clear()
