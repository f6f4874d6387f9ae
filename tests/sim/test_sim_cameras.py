"""Ray-cast RGB-D cameras: depth is geometry, poses are optical frames, labels are parts."""

from __future__ import annotations

import hashlib
import math

import mujoco
import numpy as np
import pytest

from drivers.camera import CameraIntrinsics
from drivers.transforms import invert, is_rigid
from sim.cameras import DepthNoise, RayCastCamera, head_camera, hfov_deg, wrist_camera
from sim.catalog import load_world
from sim.world import SimWorld


def _place_base(world, x, y, yaw):
    world.data.qpos[world.built.base_qpos] = (x, y, yaw)
    mujoco.mj_forward(world.model, world.data)


@pytest.fixture(scope="module")
def kitchen():
    w = SimWorld(load_world("kitchen"))
    w.step(0.2)
    return w


def _backproject(frame, v, u):
    k = frame.intrinsics
    z = float(frame.depth[v, u])
    p_cam = np.array([(u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z, 1.0])
    return (frame.T_world_cam @ p_cam)[:3]


def test_default_head_camera_is_320x240_with_87_degrees(kitchen):
    cam = head_camera(kitchen)
    assert (cam.intrinsics.width, cam.intrinsics.height) == (320, 240)
    assert hfov_deg(cam.intrinsics) == pytest.approx(87.0)


def test_depth_of_a_wall_straight_ahead_is_its_distance():
    w = SimWorld(load_world("office"))
    _place_base(w, 2.5, 1.5, 0.0)  # facing the wall at x = 5 (inner face 4.95)
    cam = RayCastCamera(
        w, "probe", w.built.base_body, w.built.T_body_head, noise=DepthNoise.none(), exclude_body=w.built.base_body
    )
    # Look level: replace the pitched mount by a level optical frame at the same place.
    T = cam.T_world_cam()
    level = np.eye(4)
    level[:3, :3] = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], float)  # optical z = world x
    level[:3, 3] = T[:3, 3]
    img = cam.cast(level)
    k = cam.intrinsics
    centre = img.depth[int(k.cy), int(k.cx)]
    assert centre == pytest.approx(4.95 - level[0, 3], abs=1e-3)
    # Depth is z in the optical frame, not the ray length: a flat wall reads the same across a row.
    row = img.depth[int(k.cy), 100:220]
    assert np.ptp(row) < 1e-3


def test_frames_are_posed_in_the_optical_convention_and_points_land_on_objects(kitchen):
    _place_base(kitchen, 2.75, 4.55, math.pi / 2)  # in front of the counter, the red mug ahead
    frame = head_camera(kitchen, noise=DepthNoise.none()).capture()
    assert is_rigid(frame.T_world_cam)
    # The optical z axis points forward (+y in the world here) and down a little; x to the right.
    z_axis, x_axis = frame.T_world_cam[:3, 2], frame.T_world_cam[:3, 0]
    assert z_axis[1] > 0.9 and z_axis[2] < 0 and x_axis[0] > 0.99
    seg = frame.segmentation
    mug_ids = [i for i, lab in seg.labels.items() if lab == ("mug", "handle")]
    vs, us = np.nonzero(np.isin(seg.ids, mug_ids))
    assert len(vs) > 20
    mug = kitchen.object_pose("red_mug")[:3, 3]
    points = np.array([_backproject(frame, v, u) for v, u in zip(vs, us)])
    # Every handle pixel back-projects to within the handle's reach of the mug's axis.
    radial = np.linalg.norm(points[:, :2] - mug[:2], axis=1)
    assert radial.max() < 0.08 and radial.min() > 0.035
    assert (points[:, 2] > mug[2]).all() and (points[:, 2] < mug[2] + 0.1).all()
    _place_base(kitchen, 5.0, 2.0, math.pi / 2)


def test_segmentation_labels_cover_objects_parts_and_ground(kitchen):
    frame = head_camera(kitchen).capture()
    seen = {frame.segmentation.labels[i] for i in np.unique(frame.segmentation.ids) if i >= 0}
    assert ("wall", "wall") in seen
    assert any(lab[0] in ("floor", "tile", "carpet") for lab in seen)
    assert frame.segmentation.ids.dtype == np.int32
    assert set(np.unique(frame.segmentation.ids)) <= set(frame.segmentation.labels) | {-1}


def test_noise_is_seeded_and_dropouts_are_invalid_depth(kitchen):
    a = head_camera(kitchen, seed=1).capture()
    b = head_camera(kitchen, seed=1).capture()
    c = head_camera(kitchen, seed=2).capture()
    digest = lambda f: hashlib.sha256(f.rgb.tobytes() + f.depth.tobytes()).hexdigest()  # noqa: E731
    assert digest(a) == digest(b) != digest(c)
    clean = head_camera(kitchen, noise=DepthNoise.none()).cast()
    hit = clean.depth > 0.2
    dropped = (a.depth == 0) & hit
    assert 0.001 < dropped.sum() / hit.sum() < 0.02
    ok = hit & (a.depth > 0)
    assert np.abs(a.depth[ok] - clean.depth[ok]).max() < 0.2
    assert np.abs(a.depth[ok] - clean.depth[ok]).mean() > 1e-4


def test_intrinsics_are_configurable(kitchen):
    k = CameraIntrinsics.from_hfov(640, 480, 70.0)
    frame = head_camera(kitchen, intrinsics=k).capture()
    assert frame.rgb.shape == (480, 640, 3) and frame.depth.shape == (480, 640)
    assert frame.intrinsics == k


def test_the_wrist_camera_rides_on_the_last_link(kitchen):
    cam = wrist_camera(kitchen)
    before = cam.T_world_cam()
    kitchen.command_arm(np.array([0.6, 1.0, -1.0, 0.0, 0.0, 0.0, 0.0]))
    kitchen.step(1.0)
    after = cam.T_world_cam()
    assert np.linalg.norm(after[:3, 3] - before[:3, 3]) > 0.1
    tcp = kitchen.body_pose(kitchen.built.tcp_body)
    cam_in_tcp = invert(tcp) @ after
    assert np.linalg.norm(cam_in_tcp[:3, 3]) < 0.12  # a few cm from the tool centre point
    assert cam_in_tcp[:3, 2] @ np.array([1.0, 0, 0]) > 0.99  # looking along the approach axis
    frame = cam.capture()
    assert frame.camera == "wrist" and frame.frame_id.startswith("wrist-")
    kitchen.command_arm(np.zeros(7))
    kitchen.step(1.0)


def test_the_wrist_camera_sees_the_object_it_approaches(table_world):
    from conftest import move_arm, solve_ik
    from scipy.spatial.transform import Rotation

    w = SimWorld(table_world)
    w.step(0.3)
    block = w.object_pose("block")[:3, 3]
    R = Rotation.from_euler("YX", [45, 90], degrees=True).as_matrix()
    target = block + np.array([0, 0, 0.015])
    q = solve_ik(w, target - 0.11 * R[:, 0], R, np.array([0, 2.0, -1.2, -0.5, 0, 1.57]))
    move_arm(w, q, -1.0, 1.5)
    w.step(0.3)
    frame = wrist_camera(w, noise=DepthNoise.none(2.0)).capture()
    ids = frame.segmentation.ids
    block_ids = [i for i, lab in frame.segmentation.labels.items() if lab == ("toy block", "block")]
    mask = np.isin(ids, block_ids)
    assert mask.sum() > 0.02 * mask.size  # a good part of the image
    vs, us = np.nonzero(mask)
    k = frame.intrinsics
    assert abs(us.mean() - k.cx) < k.width * 0.3 and abs(vs.mean() - k.cy) < k.height * 0.4
    d = frame.depth[mask]
    assert 0.07 < np.median(d) < 0.3  # close range, as the in-wrist camera is used


@pytest.mark.parametrize("threads", [2, 3, 6])
def test_a_cast_split_across_threads_equals_the_single_threaded_cast(threads):
    """Rays are independent, so the split must not change a single value, wherever things are."""
    world = SimWorld(load_world("kitchen"))
    world.command_arm(np.array([0.4, 1.2, -0.9, 0.3, -0.2, 0.5, -0.5]))
    world.command_base(0.3, 0.0, 0.4)
    world.step(0.8)  # the base, the arm and (through contacts) objects have moved off the model's rest poses
    b = world.built
    single = RayCastCamera(world, "head", b.head_camera_body, b.T_body_head, exclude_body=b.base_body, threads=1)
    split = RayCastCamera(world, "head", b.head_camera_body, b.T_body_head, exclude_body=b.base_body, threads=threads)
    for wrist in (False, True):
        if wrist:  # a camera on a moving link, looking at the arm's own neighbourhood
            single = RayCastCamera(
                world, "wrist", b.last_link_body, b.T_body_wrist, exclude_body=b.last_link_body, threads=1
            )
            split = RayCastCamera(
                world, "wrist", b.last_link_body, b.T_body_wrist, exclude_body=b.last_link_body, threads=threads
            )
        a, c = single.cast(), split.cast()
        assert (a.geom >= 0).sum() > 1000
        assert (
            np.array_equal(a.geom, c.geom) and np.array_equal(a.depth, c.depth) and np.array_equal(a.normal, c.normal)
        )
        # Noise too: each block of the image draws from its own stream, whoever renders it.
        f, g = single.capture(), split.capture()
        assert np.array_equal(f.rgb, g.rgb) and np.array_equal(f.depth, g.depth)
        assert np.array_equal(f.segmentation.ids, g.segmentation.ids)


def test_a_camera_needs_at_least_one_thread(kitchen):
    b = kitchen.built
    with pytest.raises(ValueError, match="threads must be >= 1"):
        RayCastCamera(kitchen, "head", b.head_camera_body, b.T_body_head, threads=0)
