"""Ray culling: rays that cannot meet anything movable go to the static scene, and the image
stays exactly what a cast against the full model gives."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from drivers.camera import CameraIntrinsics
from sim.cameras import head_camera, wrist_camera
from sim.catalog import load_world
from sim.ray_culling import tile_cones, tiles_meeting_spheres
from sim.world import SimWorld


def _unit_rays(width: int, height: int, f: float) -> np.ndarray:
    u, v = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
    rays = np.stack([(u - width / 2) / f, (v - height / 2) / f, np.ones_like(u)], axis=-1).reshape(-1, 3)
    return rays / np.linalg.norm(rays, axis=1, keepdims=True)


def _full_cast(camera, T, dirs_world):
    """The reference: the same rays, every one against the full model."""
    m, d = camera.world.model, camera.world.data
    dirs = np.ascontiguousarray(dirs_world).reshape(-1)
    n = len(dirs) // 3
    geom, dist, normal = np.empty(n, np.int32), np.empty(n), np.empty(3 * n)
    mujoco.mj_multiRay(m, d, np.ascontiguousarray(T[:3, 3]), dirs, None, 1, camera.exclude_body, geom, dist, normal, n,
                       camera.noise.max_range * 2.0)
    return geom, dist, normal.reshape(-1, 3)


@pytest.fixture(scope="module")
def lab():
    w = SimWorld(load_world("lab"))
    w.step(9.5)  # the visitor has walked in through the door
    return w


def test_the_static_scene_holds_the_fixed_geoms_at_the_same_poses(lab):
    scene = lab.static_scene()
    m, full = scene.model, lab.model
    assert m.njnt == 0 and m.nmocap == 0  # nothing in it can move
    for g, fg in enumerate(scene.full_geom):
        assert m.geom(g).name == full.geom(int(fg)).name
        assert np.array_equal(scene.data.geom_xpos[g], lab.data.geom_xpos[fg])
        assert np.array_equal(scene.data.geom_xmat[g], lab.data.geom_xmat[fg])
    kinds = {lab.built.geom_labels[int(fg)].kind for fg in scene.full_geom}
    assert kinds == {"ground", "wall", "receptacle"}
    assert lab.static_scene() is scene  # built once per world


@settings(max_examples=12, deadline=None)
@given(x=st.floats(0.6, 4.4), y=st.floats(0.6, 4.4), yaw=st.floats(-np.pi, np.pi),
       q=st.lists(st.floats(-1.2, 1.2), min_size=6, max_size=6), wrist=st.booleans())
def test_a_culled_cast_equals_a_cast_against_the_full_model(lab, x, y, yaw, q, wrist):
    """Wherever the robot stands and however its arm is posed, with a person in the room."""
    b = lab.built
    lab.data.qpos[b.base_qpos] = (x, y, yaw)
    lab.data.qpos[b.arm_qpos[:6]] = q
    mujoco.mj_forward(lab.model, lab.data)
    k = CameraIntrinsics.from_hfov(160, 120, 87.0)
    camera = (wrist_camera if wrist else head_camera)(lab, intrinsics=k, threads=2)
    T = camera.T_world_cam()
    img = camera.cast(T)
    geom, dist, normal = _full_cast(camera, T, img.dirs_world)
    hit = geom >= 0
    assert np.array_equal(img.geom.ravel(), geom)
    assert np.array_equal(img.normal.reshape(-1, 3)[hit], normal[hit])
    expected_depth = np.where(hit, dist * camera._cos, 0.0).astype(np.float32)
    assert np.array_equal(img.depth.ravel(), expected_depth)


def test_the_person_and_the_arm_are_cast_against_the_full_model(lab):
    """Culling must not hide what moves: the visitor is in the head camera's view, the jaws in
    the wrist camera's."""
    b = lab.built
    person = lab.person_positions()["visitor"]
    lab.data.qpos[b.base_qpos] = (person[0] - 2.0, person[1], 0.0)
    lab.data.qpos[b.arm_qpos] = 0.0  # at rest, gripper closed: the moving jaw is in the wrist view
    mujoco.mj_forward(lab.model, lab.data)
    head = head_camera(lab).cast()
    labels = lab.built.geom_labels
    assert any(labels[g].kind == "person" for g in np.unique(head.geom) if g >= 0)
    wrist = wrist_camera(lab).cast()
    seen = {(labels[g].kind, labels[g].part_label) for g in np.unique(wrist.geom) if g >= 0}
    assert ("robot", "jaw") in seen and ("robot", "body") in seen  # the jaw and the B1 below it


@settings(max_examples=60, deadline=None)
@given(rotvec=st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3),
       center=st.lists(st.floats(-4.0, 4.0), min_size=3, max_size=3), radius=st.floats(0.01, 1.0),
       tile=st.sampled_from([1, 4, 7, 16]))
def test_a_tile_is_flagged_whenever_one_of_its_rays_meets_the_sphere(rotvec, center, radius, tile):
    """The cone test is conservative: brute force over every ray never finds a missed tile."""
    width, height = 48, 36
    rays_cam = _unit_rays(width, height, 30.0)
    cones = tile_cones(rays_cam, width, height, tile)
    R = Rotation.from_rotvec(rotvec).as_matrix()
    origin = np.array([0.3, -0.2, 1.0])
    c = np.array(center)
    flagged = tiles_meeting_spheres(cones, R, origin, c[None, :], np.array([radius]), cutoff=100.0)
    rays = rays_cam @ R.T
    oc = c - origin
    along = rays @ oc
    miss_sq = oc @ oc - along**2
    hits = (along > 0) & (miss_sq <= radius**2) | (oc @ oc <= radius**2)
    assert not np.any(hits & ~flagged[cones.pixel_tile])


def test_spheres_around_the_camera_or_beyond_the_cutoff():
    cones = tile_cones(_unit_rays(32, 24, 20.0), 32, 24)
    origin, R = np.zeros(3), np.eye(3)
    around = tiles_meeting_spheres(cones, R, origin, np.array([[0.1, 0.0, 0.0]]), np.array([0.5]), cutoff=10.0)
    assert around.all()
    ahead_far = tiles_meeting_spheres(cones, R, origin, np.array([[0.0, 0.0, 30.0]]), np.array([1.0]), cutoff=10.0)
    assert not ahead_far.any()
    ahead = tiles_meeting_spheres(cones, R, origin, np.array([[0.0, 0.0, 3.0]]), np.array([0.05]), cutoff=10.0)
    assert 0 < ahead.sum() < cones.count  # a small sphere straight ahead flags the middle only
    with pytest.raises(ValueError, match="tile_px"):
        tile_cones(_unit_rays(4, 4, 2.0), 4, 4, 0)
