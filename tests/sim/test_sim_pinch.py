"""The grasp weld is a judge: it holds only a real pinch.

Each test puts the real Z1 gripper of the MuJoCo model somewhere on a real object, closes it
with the servo, and reads what the simulator decided. The things that must not happen (a jaw tip
pressed on a top face, a handle under one jaw and the body under the other, a face brushed in
passing, a flat thing lifted) are tried as hard as the things that must.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import move_arm, solve_ik
from scipy.spatial.transform import Rotation

from motion.grasp import max_jaw_gap as max_gap
from motion.grasp import z1_jaws
from sim.pinch import FIXED_JAW, JawBox, JawContact, find_pinch
from sim.world import SimWorld
from sim.world_spec import parse_world

BENCH = """
name: pinch_bench
bounds: [[-2, -2], [3, 2]]
robot_start: [0, 0, 0]
receptacles:
  - {{name: bench_table, kind: table, label: table, pose: [0.9, 0, 0], size: [0.7, 0.8, 0.55]}}
objects:
  - {{name: thing, template: {template}, on: bench_table, at: [-0.3, 0.0], yaw: {yaw}}}
"""
FIXED_FACE = -z1_jaws().fixed_face  # m: the fixed jaw's face below the TCP along the closing axis


def _world(template: str, yaw: float = 0.0) -> SimWorld:
    w = SimWorld(parse_world(BENCH.format(template=template, yaw=yaw), source=f"{template}.yaml"))
    w.step(0.3)  # settle on the table
    return w


def _top_down(axis_yaw_deg: float) -> np.ndarray:
    """TCP rotation: approach straight down, jaws closing along a horizontal axis at `axis_yaw_deg`."""
    a = math.radians(axis_yaw_deg)
    x = np.array([0.0, 0.0, -1.0])
    z = np.array([math.cos(a), math.sin(a), 0.0])
    return np.column_stack([x, np.cross(z, x), z])


def _grasp_and_lift(
    w: SimWorld,
    tcp: np.ndarray,
    R: np.ndarray,
    gripper_open: float = -1.0,
    lift: float = 0.12,
    open_mid_lift: bool = False,
):
    """Pre-grasp 10 cm above, down to `tcp`, close and wait, lift. Returns (grasp at close,
    grasp after the lift, rise of the object (m), parts each jaw touched while closing)."""
    z0 = w.object_pose("thing")[2, 3]
    q_pre = solve_ik(w, tcp + [0, 0, 0.1], R, np.array([0, 1.5, -1.0, -0.5, 0, 0]))
    q_at = solve_ik(w, tcp, R, q_pre)
    q_up = solve_ik(w, tcp + [0, 0, lift], R, q_at)
    move_arm(w, q_pre, gripper_open, 1.5)
    move_arm(w, q_at, gripper_open, 1.0)
    touched: list[tuple[set[str], set[str]]] = []
    w.command_arm(np.append(q_at, 0.0))
    for _ in range(200):  # 0.4 s: the jaws close and squeeze
        w.step(0.002)
        cs = w._jaw_contacts().get("thing", [])
        touched.append(({c.part for c in cs if c.jaw == 0}, {c.part for c in cs if c.jaw == 1}))
    at_close = w.grasp
    if open_mid_lift:
        q_mid = solve_ik(w, tcp + [0, 0, lift / 2], R, q_at)
        move_arm(w, q_mid, 0.0, 0.6)
        move_arm(w, q_mid, gripper_open, 0.3)
    move_arm(w, q_up, 0.0 if not open_mid_lift else gripper_open, 1.0)
    w.step(0.5)
    return at_close, w.grasp, float(w.object_pose("thing")[2, 3] - z0), touched


# -- what must hold -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "template,point,axis_yaw,width",
    [
        ("screwdriver", (-0.05, 0.0, 0.014), 90.0, 0.028),  # the grip, across its 28 mm diameter
        ("cart", (-0.11, 0.0, 0.16), 0.0, 0.02),  # the push bar, across its 20 mm
        ("mug", (0.068, 0.0, 0.06), 90.0, 0.016),  # the handle's bar, across its 16 mm
    ],
)
def test_a_clean_pinch_welds_and_the_object_lifts(template, point, axis_yaw, width):
    w = _world(template)
    T = w.object_pose("thing")
    R = _top_down(axis_yaw)
    p = T[:3, 3] + T[:3, :3] @ np.array(point)
    # The fixed jaw's face 1 mm off the part's near side; the moving jaw closes onto the far side.
    tcp = p - R[:, 2] * (width / 2 + 0.001 - FIXED_FACE)
    at_close, held, rise, _ = _grasp_and_lift(w, tcp, R)
    part = {"screwdriver": "grip", "cart": "bar", "mug": "handle"}[template]
    assert at_close is not None and at_close.instance == "thing" and at_close.parts == (part,)
    assert at_close.pinch_angle_deg >= 150.0
    assert at_close.fixed_contact.part == part and at_close.moving_contact.part == part
    assert held is not None and rise > 0.08


def test_a_pinch_that_opens_mid_lift_drops_the_object():
    w = _world("screwdriver")
    T = w.object_pose("thing")
    R = _top_down(90.0)
    p = T[:3, 3] + T[:3, :3] @ np.array([-0.05, 0.0, 0.014])
    at_close, held, rise, _ = _grasp_and_lift(w, p - R[:, 2] * (0.015 - FIXED_FACE), R, open_mid_lift=True)
    assert at_close is not None
    assert held is None and rise < 0.02  # back on the table


# -- what must not ------------------------------------------------------------------------------


@pytest.mark.parametrize("template,height", [("notebook", 0.02), ("tape", 0.05), ("phone", 0.01)])
@pytest.mark.parametrize("axis_yaw", [0.0, 90.0])
def test_jaw_tips_pressed_on_a_flat_things_top_face_do_not_weld(template, height, axis_yaw):
    both_pressed = False
    # Tilted a few degrees towards the moving jaw, whose tip is a hair shorter: then both tips
    # press the top face at once (what the lenient weld took for a grasp).
    for tilt in (2.5, 3.0, 3.5):
        w = _world(template)
        R = _top_down(axis_yaw) @ Rotation.from_euler("y", tilt, degrees=True).as_matrix()
        top = w.object_pose("thing")[:3, 3] + [0, 0, height]
        tcp = top + np.array([0.0, 0.0, z1_jaws().tip_x - 0.004])  # the tips 4 mm into the top face
        at_close, held, rise, touched = _grasp_and_lift(w, tcp, R, gripper_open=-0.15)
        both_pressed = both_pressed or any(j0 and j1 for j0, j1 in touched)
        assert at_close is None and held is None
        assert rise < 0.01  # nothing lifted it
    assert both_pressed


@pytest.mark.parametrize("template,height", [("notebook", 0.02), ("tape", 0.05), ("phone", 0.01)])
@pytest.mark.parametrize("axis_yaw", [0.0, 90.0])
def test_a_flat_thing_wider_than_the_jaws_cannot_be_lifted_by_closing_across_it(template, height, axis_yaw):
    w = _world(template)
    R = _top_down(axis_yaw)
    centre = w.object_pose("thing")[:3, 3] + [0, 0, height / 2]
    # The jaws wide open and lowered round it as far as the table lets them (the tips 2 mm above it).
    tcp = centre + np.array([0.0, 0.0, z1_jaws().tip_x + 0.002 - height / 2])
    tcp = tcp + R[:, 2] * 0.02  # centred between the faces of the open jaws
    at_close, held, rise, _ = _grasp_and_lift(w, tcp, R, gripper_open=-1.5)
    assert at_close is None and held is None
    assert rise < 0.01


def test_one_jaw_on_a_mugs_handle_and_the_other_on_its_body_does_not_weld():
    w = _world("mug", yaw=90.0)  # the handle points +y
    R = _top_down(90.0)  # the jaws close along y: from the body's side onto the handle's arm
    tcp = w.object_pose("thing")[:3, 3] + np.array([0.02, -0.02, 0.06])
    at_close, held, rise, touched = _grasp_and_lift(w, tcp, R)
    mixed = [
        t
        for t in touched
        if ("handle" in t[0] and "body" in t[1] and "handle" not in t[1])
        or ("body" in t[0] and "handle" in t[1] and "handle" not in t[0])
    ]
    assert len(mixed) > 20  # the case under test: handle under one jaw, body under the other
    assert at_close is None and held is None


def test_jaws_brushing_past_a_cans_flank_while_closing_do_not_weld():
    w = _world("can")
    R = _top_down(90.0)
    axis_point = w.object_pose("thing")[:3, 3] + [0, 0, 0.1]
    # The open jaws over the can, 35 mm to one side of its axis: closing, their edges catch the
    # flank, push the can aside and slide past it.
    tcp = axis_point - R[:, 2] * (max_gap() / 2 - FIXED_FACE) + R[:, 1] * 0.035
    at_close, held, rise, touched = _grasp_and_lift(w, tcp, R, gripper_open=-0.8)
    assert sum(bool(j0 and j1) for j0, j1 in touched) > 20  # both jaws on it: the lenient weld fired
    assert at_close is None and held is None
    assert w.arm_q()[6] == pytest.approx(0.0, abs=0.02)  # the jaws closed past it
    assert rise < 0.01


def test_the_pinch_test_rejects_the_normals_the_lenient_weld_accepted():
    # The README demo's weld, as printed by a user: one jaw on the handle, normal about
    # (0.97, -0.24, 0), the other on the body, about (-0.18, -0.98, 0): 87 degrees apart.
    box = JawBox(np.eye(4), np.array([0.04, 0.0175, 0.006]), 1.0)
    moving = JawBox(np.eye(4), np.array([0.04, 0.0175, 0.006]), -1.0)
    fixed = JawContact(FIXED_JAW, "handle", (0.0, 0.0, 0.006), (0.97, -0.24, 0.0))
    other = JawContact(1, "body", (0.0, 0.0, -0.006), (-0.18, -0.98, 0.0))
    assert find_pinch("mug", [fixed, other], (box, moving), np.array([1.0, 0.0, 0.0])) is None
