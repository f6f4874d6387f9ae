"""The MuJoCo world: the base collides, the arm tracks, grasps come from contact, people walk."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from conftest import move_arm, solve_ik
from scipy.spatial.transform import Rotation

from sim.catalog import load_world
from sim.world import SimWorld, person_position


def _place_base(world: SimWorld, x: float, y: float, yaw: float) -> None:
    world.data.qpos[world.built.base_qpos] = (x, y, yaw)
    mujoco.mj_forward(world.model, world.data)


def test_the_base_follows_body_frame_velocity_commands():
    w = SimWorld(load_world("kitchen"))  # starts at (5, 2) facing +y
    w.command_base(0.5, 0.0, 0.0)
    w.step(1.0)
    x, y, yaw = w.base_pose()
    assert x == pytest.approx(5.0, abs=0.01) and y == pytest.approx(2.5, abs=0.02)
    assert w.base_velocity()[0] == pytest.approx(0.5, abs=0.01)
    w.command_base(0.0, 0.0, 0.5)
    w.step(1.0)
    assert w.base_pose()[2] == pytest.approx(math.pi / 2 + 0.5, abs=0.02)


def test_the_base_cannot_drive_through_furniture_and_the_contact_is_recorded():
    w = SimWorld(load_world("kitchen"))
    _place_base(w, 5.0, 3.0, math.pi)  # facing the island (x 2.2..3.8, y 2.6..3.4)
    w.command_base(0.8, 0.0, 0.0)
    w.step(4.0)
    x, y, _ = w.base_pose()
    half_length = w.built.robot.body_half_extents[0]
    assert x == pytest.approx(3.8 + half_length, abs=0.03)  # stopped at the island's edge
    assert abs(w.base_velocity()[0]) < 0.05
    assert [c.instance for c in w.contacts if c.robot_part == "base"] == ["kitchen_island"]


def test_the_base_cannot_drive_through_a_wall():
    w = SimWorld(load_world("office"))  # the wall at x = 5
    _place_base(w, 4.0, 1.9, 0.0)
    w.command_base(1.0, 0.0, 0.0)
    w.step(3.0)
    assert w.base_pose()[0] < 5.0 - 0.05 - w.built.robot.body_half_extents[0] + 0.02
    assert any(c.object_label == "wall" for c in w.contacts)


def test_the_arm_tracks_position_targets_with_gravity_held():
    w = SimWorld(load_world("lab"))
    q = np.array([0.3, 1.2, -1.0, 0.2, -0.3, 0.5])
    move_arm(w, q, -0.8, 1.0)
    w.step(0.5)
    assert np.allclose(w.arm_q()[:6], q, atol=0.01)
    assert w.arm_q()[6] == pytest.approx(-0.8, abs=0.01)


def _side_grasp(w: SimWorld, point: np.ndarray, stator_side_offset: float):
    """Approach `point` 45 deg from above with the jaws closing along world y; close; lift."""
    R = Rotation.from_euler("YX", [45, 90], degrees=True).as_matrix()
    approach = R[:, 0]
    target = point + np.array([0.0, stator_side_offset, 0.0])
    q_pre = solve_ik(w, target - 0.12 * approach, R, np.array([0, 2.0, -1.2, -0.5, 0, 1.57]))
    q_at = solve_ik(w, target, R, q_pre)
    q_up = solve_ik(w, target + np.array([0, 0, 0.15]), R, q_at)
    move_arm(w, q_pre, -1.3, 1.5)
    move_arm(w, q_at, -1.3, 1.0)
    move_arm(w, q_at, 0.0, 1.0)
    w.step(0.2)  # the jaws come to rest on the part: a squeeze, as the grasp skill waits for it
    grasp = w.grasp
    move_arm(w, q_up, 0.0, 1.5)
    w.step(0.5)
    return grasp, q_up


def _block_side_grasp(table_world):
    """A fresh world, the block's rest position, and `_side_grasp` of it: (world, rest, grasp, q_up)."""
    w = SimWorld(table_world)
    w.step(0.3)
    rest = w.object_pose("block")[:3, 3].copy()
    grasp, q_up = _side_grasp(w, rest + [0, 0, 0.015], 0.018)
    return w, rest, grasp, q_up


def test_closing_both_jaws_on_an_object_grasps_it_and_it_stays_while_lifted(table_world):
    w, rest, grasp, q_up = _block_side_grasp(table_world)
    assert grasp is not None and grasp.instance == "block" and grasp.parts == ("block",)
    assert w.object_pose("block")[2, 3] > rest[2] + 0.1  # lifted with the gripper
    assert w.arm_q()[6] < -0.03  # the gripper stalls on the block, it does not close fully
    assert w.arm_tau()[6] > 1.0  # and pushes on it
    move_arm(w, q_up, -1.2, 0.3)  # open: the block drops back onto the table
    w.step(1.0)
    assert w.grasp is None
    assert w.object_pose("block")[2, 3] < rest[2] + 0.05


def test_a_mug_grasped_by_its_handle_records_the_handle(table_world):
    w = SimWorld(table_world)
    w.step(0.3)
    T = w.object_pose("cup")
    # The handle bar: 0.068 m along the mug's x axis, at mid height (see the mug template).
    handle = T[:3, 3] + T[:3, :3] @ np.array([0.068, 0.0, 0.0475])
    approach = Rotation.from_euler("YX", [45, 90], degrees=True).as_matrix()[:, 0]
    # The jaws reach 3 cm past the TCP: hold back so their tips stay clear of the mug's body.
    grasp, _ = _side_grasp(w, handle - 0.015 * approach, 0.002)
    assert grasp is not None and grasp.instance == "cup"
    assert grasp.parts == ("handle",)


def test_closing_the_gripper_on_nothing_grasps_nothing():
    w = SimWorld(load_world("lab"))
    move_arm(w, np.array([0, 1.2, -1.0, 0, 0, 0]), -1.0, 0.5)
    move_arm(w, np.array([0, 1.2, -1.0, 0, 0, 0]), 0.0, 0.5)
    w.step(0.3)
    assert w.grasp is None
    assert w.arm_q()[6] == pytest.approx(0.0, abs=0.02)


def test_scene_change_objects_appear_at_their_time():
    w = SimWorld(load_world("lab"))  # the apple appears at t = 20 s
    assert not w.object_present("apple")
    assert np.linalg.norm(w.object_pose("apple")[:2, 3]) > 100  # parked out of the world
    w.step(19.9)
    assert not w.object_present("apple")
    w.step(0.2)
    assert w.object_present("apple")
    table = load_world("lab").receptacle("lab_table")
    assert w.object_pose("apple")[:2, 3] == pytest.approx([table.pose[0], table.pose[1] - 0.15], abs=0.01)


def test_people_walk_their_waypoints_and_the_lab_visitor_comes_in():
    lab = load_world("lab")
    visitor = lab.people[0]
    assert person_position(visitor, 0.0)[:2] == pytest.approx(visitor.waypoints[0])
    end = person_position(visitor, 1000.0)[:2]
    assert end == pytest.approx(visitor.waypoints[-1])
    w = SimWorld(lab)
    w.step(visitor.start_time + 3.0)
    mid = w.data.mocap_pos[w.built.people_mocap["visitor"]]
    walked = 3.0 * visitor.speed
    assert np.linalg.norm(mid[:2] - np.array(visitor.waypoints[0])) == pytest.approx(walked, abs=0.02)


def test_the_ground_under_the_robot_is_labelled():
    lot = load_world("parking_lot")
    assert lot.ground_label(2.0, 3.5) == "lawn"
    assert lot.ground_label(2.0, 6.0) == "road"
    assert lot.ground_label(2.0, 0.5) == "sidewalk"


def test_every_geom_in_every_builtin_world_has_an_object_and_part_label():
    for name in ("lab", "meeting_room", "kitchen", "office", "parking_lot"):
        w = SimWorld(load_world(name))
        labels = w.built.geom_labels
        assert all(lab is not None and lab.object_label and lab.part_label for lab in labels), name
        assert (w.built.geom_segment >= 0).all()


def test_a_slipping_grasp_drops_the_object(table_world):
    w = SimWorld(table_world)
    w.step(0.3)
    rest = w.object_pose("block")[:3, 3].copy()
    w.slip_grasps = True
    grasp, _ = _side_grasp(w, rest + [0, 0, 0.015], 0.018)
    assert grasp is None and w.grasp is None
    assert w.object_pose("block")[2, 3] < rest[2] + 0.05  # not carried up with the gripper


def test_release_grasp_drops_a_held_object(table_world):
    w, rest, grasp, _ = _block_side_grasp(table_world)
    assert grasp is not None
    assert w.release_grasp() == grasp and w.grasp is None
    w.step(1.0)
    assert w.object_pose("block")[2, 3] < rest[2] + 0.05


def test_the_base_fits_through_the_meeting_rooms_narrow_entrance():
    w = SimWorld(load_world("meeting_room"))  # entrance centred at x = 3.0 in the wall at y = 1.3
    _place_base(w, 3.0, 0.6, math.pi / 2)
    w.command_base(0.5, 0.0, 0.0)
    w.step(3.0)
    assert w.base_pose()[1] > 1.3 + 0.6  # through the door, into the room
    assert not [c for c in w.contacts if c.robot_part == "base"]


def test_the_base_does_not_fit_through_the_entrance_sideways():
    w = SimWorld(load_world("meeting_room"))
    _place_base(w, 3.0, 0.6, 0.0)  # 1 m long body across a 0.85 m gap
    w.command_base(0.0, 0.25, 0.0)  # sideways walk (the B1's lateral range)
    w.step(4.0)
    assert w.base_pose()[1] < 1.3
    assert any(c.object_label == "wall" for c in w.contacts)


def test_the_robot_driving_into_a_person_is_a_recorded_contact():
    from sim.world_spec import parse_world

    spec = parse_world("""
name: walk_in
bounds: [[0, 0], [6, 4]]
robot_start: [2, 2, 0]
people: [{name: bystander, waypoints: [[4.0, 2.0]]}]
""")
    w = SimWorld(spec)
    w.command_base(0.5, 0.0, 0.0)
    w.step(3.0)
    hits = [c for c in w.contacts if c.object_label == "person"]
    assert hits and hits[0].instance == "bystander" and hits[0].robot_part == "base"
    # the body's front (0.5 m ahead of its centre) meets the person's 0.22 m radius
    assert hits[0].time == pytest.approx((4.0 - 2.0 - 0.5 - 0.22) / 0.5, abs=0.3)


def test_a_held_object_keeps_the_jaws_open_and_loaded_while_the_pinch_holds(table_world):
    w, rest, grasp, q_up = _block_side_grasp(table_world)
    assert grasp is not None
    q_held = w.arm_q()[6]
    move_arm(w, q_up, 0.0, 0.5)
    assert w.grasp is not None
    assert w.arm_q()[6] == pytest.approx(q_held, abs=0.01)
    assert w.arm_tau()[6] > 1.0
    move_arm(w, q_up, -1.2, 0.5)  # opening releases the weld and the closing limit
    assert w.grasp is None and w.arm_q()[6] < -0.9
    move_arm(w, q_up, 0.0, 0.6)
    w.step(0.5)
    assert w.arm_q()[6] == pytest.approx(0.0, abs=0.02)


def _shift_held(w: SimWorld, instance: str, shift_tcp: tuple[float, float, float]) -> None:
    """Move where the weld holds `instance` by `shift_tcp` (m, TCP frame: x along the fingers,
    z from the fixed jaw towards the moving one)."""
    eq = w.built.object_weld[instance]
    R_world_gripper = w.data.xmat[w.built.gripper_body].reshape(3, 3)
    R_world_tcp = w.data.xmat[w.built.tcp_body].reshape(3, 3)
    w.model.eq_data[eq, 3:6] += R_world_gripper.T @ R_world_tcp @ np.asarray(shift_tcp)


def test_a_held_object_a_hair_off_one_jaw_is_still_held(table_world):
    # Once welded, the soft contacts relax and flicker at hundredths of a mm: still a pinch.
    w, rest, grasp, _ = _block_side_grasp(table_world)
    assert grasp is not None
    _shift_held(w, "block", (0.0, 0.0, 0.0005))  # half a mm off the fixed jaw
    w.step(0.3)
    assert w.grasp is not None and w.object_pose("block")[2, 3] > rest[2] + 0.1


def test_a_held_object_does_not_sag_in_the_jaws(table_world):
    # A squeezed part stays where the jaws met it; a soft weld let it sink off the upper jaw.
    w, rest, grasp, _ = _block_side_grasp(table_world)
    assert grasp is not None

    def in_gripper() -> np.ndarray:
        R = w.data.xmat[w.built.gripper_body].reshape(3, 3)
        return R.T @ (w.object_pose("block")[:3, 3] - w.data.xpos[w.built.gripper_body])

    before = in_gripper()
    w.step(1.0)
    assert np.linalg.norm(in_gripper() - before) < 0.0005


def test_a_jaw_that_comes_off_a_held_object_loses_the_pinch_and_the_object_drops(table_world):
    w, rest, grasp, _ = _block_side_grasp(table_world)
    assert grasp is not None and w.object_pose("block")[2, 3] > rest[2] + 0.1
    _shift_held(w, "block", (0.1, 0.0, 0.0))  # pulled out past the finger tips
    w.step(0.1)
    assert w.grasp is None
    w.step(1.0)
    assert w.object_pose("block")[2, 3] < rest[2] + 0.05


def test_the_arm_torques_carry_gravity_and_the_held_weight(table_world):
    w = SimWorld(table_world)
    w.step(0.3)
    rest = w.object_pose("block")[:3, 3].copy()
    R = Rotation.from_euler("YX", [45, 90], degrees=True).as_matrix()
    q_out = solve_ik(w, rest + [-0.1, 0.018, 0.2], R, np.array([0, 2.0, -1.2, -0.5, 0, 1.57]))
    move_arm(w, q_out, -1.2, 1.0)
    w.step(0.3)
    empty = w.arm_tau()[1]
    assert abs(empty) > 1.0  # the shoulder holds the outstretched arm up
    grasp, q_up = _side_grasp(w, rest + [0, 0, 0.015], 0.018)
    assert grasp is not None
    move_arm(w, q_out, 0.0, 1.0)
    w.step(0.3)
    mass = w.model.body_subtreemass[w.built.object_body["block"]]
    assert abs(w.arm_tau()[1]) > abs(empty) + 0.5 * mass * 9.81 * 0.2  # and the block's weight


@pytest.mark.parametrize("name", ["meeting_room", "lab", "kitchen"])
def test_every_doorway_is_as_wide_in_the_physics_as_in_the_world_file(name: str) -> None:
    world = SimWorld(load_world(name))
    m = world.model
    for i, wall in enumerate(world.spec.walls):
        if not wall.doorways:
            continue
        (x0, y0), (x1, y1) = wall.start, wall.end
        u = np.array([x1 - x0, y1 - y0]) / wall.length
        spans = sorted(
            (
                float((m.geom_pos[g][:2] - (x0, y0)) @ u - m.geom_size[g][0]),
                float((m.geom_pos[g][:2] - (x0, y0)) @ u + m.geom_size[g][0]),
            )
            for g, label in enumerate(world.built.geom_labels)
            if label is not None and label.instance == f"wall{i}"
        )
        gaps = [b0 - a1 for (_, a1), (b0, _) in zip(spans, spans[1:])]
        inner = [d for d in wall.doorways if d.at - d.width / 2 > 1e-3 and d.at + d.width / 2 < wall.length - 1e-3]
        assert sorted(round(g, 6) for g in gaps) == sorted(round(d.width, 6) for d in inner)
        assert spans[0][0] <= -wall.thickness / 2 + 1e-9 or wall.doorways[0].at - wall.doorways[0].width / 2 <= 1e-3


def test_a_person_waits_rather_than_walk_into_the_standing_robot_then_walks_on():
    lab = load_world("lab")
    visitor = lab.people[0]
    end = np.array(visitor.waypoints[-1])
    w = SimWorld(lab)
    _place_base(w, float(end[0]) - 0.3, float(end[1]) - 0.3, 0.0)  # parked on the visitor's way
    w.step(visitor.start_time + 12.0)  # long enough to have walked all the way
    assert "visitor" not in {c.instance for c in w.contacts}
    x, y = w.person_positions()["visitor"]
    assert w._gap_to_body(x, y) >= visitor.radius  # stopped short of the body
    assert np.hypot(x - end[0], y - end[1]) > 0.3  # and so not at the end of the walk
    assert w.data.mocap_pos[w.built.people_mocap["visitor"]][:2] == pytest.approx((x, y))
    _place_base(w, 1.0, 1.0, 0.0)  # the robot goes away
    w.step(5.0)
    assert w.person_positions()["visitor"] == pytest.approx(tuple(end), abs=1e-6)
