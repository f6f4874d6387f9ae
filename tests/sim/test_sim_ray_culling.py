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
    mujoco.mj_multiRay(
        m,
        d,
        np.ascontiguousarray(T[:3, 3]),
        dirs,
        None,
        1,
        camera.exclude_body,
        geom,
        dist,
        normal,
        n,
        camera.noise.max_range * 2.0,
    )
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
@given(
    x=st.floats(0.6, 4.4),
    y=st.floats(0.6, 4.4),
    yaw=st.floats(-np.pi, np.pi),
    q=st.lists(st.floats(-1.2, 1.2), min_size=6, max_size=6),
    wrist=st.booleans(),
)
def test_a_culled_cast_equals_a_cast_against_the_full_model(lab, x, y, yaw, q, wrist):
    """Wherever the robot stands and however its arm is posed, with a person in the room: every
    pixel off the ground is exactly what the full model gives; the ground (closed form, see
    sim.ground_rays) differs only at region edges, by millimetres."""
    b = lab.built
    lab.data.qpos[b.base_qpos] = (x, y, yaw)
    lab.data.qpos[b.arm_qpos[:6]] = q
    mujoco.mj_forward(lab.model, lab.data)
    k = CameraIntrinsics.from_hfov(160, 120, 87.0)
    camera = (wrist_camera if wrist else head_camera)(lab, intrinsics=k, threads=2)
    T = camera.T_world_cam()
    img = camera.cast(T)
    geom, dist, normal = _full_cast(camera, T, img.dirs_world)
    mine = img.geom.ravel()
    is_ground = np.zeros(lab.model.ngeom + 1, dtype=bool)  # index -1 (no hit): not ground
    is_ground[[g for g, lab_ in enumerate(b.geom_labels) if lab_ is not None and lab_.kind == "ground"]] = True
    differ = mine != geom
    assert differ.mean() < 0.005
    assert np.all(is_ground[mine[differ]] | is_ground[geom[differ]])  # only where the ground meets something
    same = ~differ & (geom >= 0)
    exact = same & ~is_ground[geom]
    assert np.array_equal(img.normal.reshape(-1, 3)[exact], normal[exact])
    expected_depth = (dist * camera._cos).astype(np.float32)
    assert np.array_equal(img.depth.ravel()[exact], expected_depth[exact])
    on_ground = same & is_ground[geom]
    assert np.all(np.abs(img.depth.ravel()[on_ground] - expected_depth[on_ground]) < 0.005)
    # Normals differ only where MuJoCo sees a region's 1 mm side face: a few pixels at its edges.
    side = np.any(img.normal.reshape(-1, 3)[on_ground] != normal[on_ground], axis=1)
    assert side.sum() <= 0.005 * max(int(on_ground.sum()), 200)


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
@given(
    rotvec=st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3),
    center=st.lists(st.floats(-4.0, 4.0), min_size=3, max_size=3),
    radius=st.floats(0.01, 1.0),
    tile=st.sampled_from([1, 4, 7, 16]),
)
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


def test_the_ground_plan_paints_the_last_region_on_top_and_misses_upward_rays():
    from sim.ground_rays import GroundPlan

    plan = GroundPlan(
        plane_geom=0,
        region_geoms=np.array([7, 9], dtype=np.int32),
        region_rect=np.array([[0.0, 0.0, 4.0, 4.0], [1.0, 1.0, 2.0, 2.0]]),
        region_top=np.array([0.0015, 0.0025]),
    )
    origin = np.array([0.0, 0.0, 1.0])
    targets = np.array([[-1.0, -1.0, 0.0], [3.0, 3.0, 0.0], [1.5, 1.5, 0.0]])  # plane, region 7, region 9
    dirs = targets - origin
    dirs = np.vstack([dirs / np.linalg.norm(dirs, axis=1, keepdims=True), [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]])
    t, geom = plan.hit(origin, dirs)
    assert list(geom) == [0, 7, 9, -1, -1]
    assert np.isinf(t[3:]).all()
    heights = origin[2] + t[:3] * dirs[:3, 2]
    assert np.allclose(heights, [0.0, 0.0015, 0.0025])
    t_below, g_below = plan.hit(np.array([0.5, 0.5, -0.2]), np.array([[0.0, 0.0, -1.0]]))
    assert g_below[0] == -1 and np.isinf(t_below[0])  # seen from below, the ground is not there


def test_the_static_scene_casts_no_ground_geom_and_plans_every_region(lab):
    scene = lab.static_scene()
    m, b = scene.model, lab.built
    ground_full = {g for g, lab_ in enumerate(b.geom_labels) if lab_ is not None and lab_.kind == "ground"}
    skipped = {int(scene.full_geom[g]) for g in range(m.ngeom) if scene.ray_groups[m.geom_group[g]] == 0}
    assert skipped == ground_full
    assert {scene.ground.plane_geom, *scene.ground.region_geoms.tolist()} == ground_full
    assert len(scene.ground.region_geoms) == len(lab.spec.regions)
