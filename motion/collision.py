"""Collision checking of the Z1 links (coal through pinocchio) against themselves and the scene.

Self-collision: every pair of link shapes from the URDF except those on the same or adjacent
joints (their primitives touch at the joint by construction, like MoveIt's "adjacent" rule).

Scene: a `CollisionScene` in `map` built from perception output, any of
- boxes (size, pose), e.g. a table top or a cluster's bounding box;
- points (N, 3), turned into a coal OcTree of `resolution` m;
- a distance function (perception's `PerceptionService.distance`, (N, 3) -> (N,) m), checked
  against spheres enclosing the link shapes (a function gives distances, not geometry). When it
  takes `max_distance` (perception's does), collision checks pass the largest sphere radius plus
  the margin: farther points cannot decide a check, and the bounded search is much faster.
`ArmCollision.set_scene(scene, T_map_arm)` places it in the arm frame.

Thread use: an `ArmCollision` owns pinocchio/coal data; one instance per thread (`copy()`).
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass, field
from typing import Callable

import coal
import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from drivers import b1_model
from drivers.transforms import Matrix4, invert, transform_points
from motion.z1_kinematics import Z1Kinematics

DistanceFn = Callable[[NDArray[np.float64]], NDArray[np.float64]]


class CollisionSceneError(ValueError):
    """Bad scene geometry (shape, non-finite values, non-positive sizes)."""


@dataclass(frozen=True)
class Box:
    """A solid box of `size` (3,) m centred at `T_map_box`."""

    size: NDArray[np.float64]
    T_map_box: Matrix4


@dataclass
class CollisionScene:
    """Obstacles in `map`: boxes, points (octree of `resolution` m), a distance function."""

    boxes: list[Box] = field(default_factory=list)
    points: NDArray[np.float64] | None = None
    resolution: float = 0.02
    distance: DistanceFn | None = None

    def __post_init__(self) -> None:
        for n, b in enumerate(self.boxes):
            size = np.asarray(b.size, dtype=np.float64)
            if size.shape != (3,) or not np.all(size > 0) or not np.all(np.isfinite(size)):
                raise CollisionSceneError(f"CollisionScene.boxes[{n}].size: need 3 positive m, got {b.size!r}")
            if np.asarray(b.T_map_box).shape != (4, 4):
                raise CollisionSceneError(f"CollisionScene.boxes[{n}].T_map_box: need a 4x4 pose")
        if self.points is not None:
            p = np.asarray(self.points, dtype=np.float64)
            if p.ndim != 2 or p.shape[1] != 3 or not np.all(np.isfinite(p)):
                raise CollisionSceneError(f"CollisionScene.points: need finite (N, 3), got shape {p.shape}")
            self.points = p
        if not self.resolution > 0:
            raise CollisionSceneError(f"CollisionScene.resolution: need > 0 m, got {self.resolution}")

    @staticmethod
    def from_box_bounds(lower: NDArray[np.floating], upper: NDArray[np.floating]) -> Box:
        """An axis-aligned box from its corners (e.g. a perception `Cluster`'s lower/upper)."""
        lo, hi = np.asarray(lower, dtype=np.float64), np.asarray(upper, dtype=np.float64)
        T = np.eye(4)
        T[:3, 3] = (lo + hi) / 2
        return Box(size=np.maximum(hi - lo, 1e-3), T_map_box=T)

    def without_points_near(self, center: NDArray[np.floating], radius: float) -> "CollisionScene":
        """A copy with the points within `radius` m of `center` removed (the object to grasp)."""
        pts = None
        if self.points is not None:
            keep = np.linalg.norm(self.points - np.asarray(center), axis=1) > radius
            pts = self.points[keep]
        return CollisionScene(list(self.boxes), pts, self.resolution, self.distance)


def _enclosing_spheres(shape: coal.CollisionGeometry, cell: float = 0.03) -> list[tuple[NDArray[np.float64], float]]:
    """Spheres (centre in the shape frame, radius) covering a box or cylinder (or its bound):
    one per cell of a grid no coarser than `cell` m over its bounding box, each enclosing its
    cell, so the cover sticks out of the shape by at most about `cell` m."""
    if isinstance(shape, coal.Sphere):
        return [(np.zeros(3), float(shape.radius))]
    if isinstance(shape, coal.Box):
        half = np.asarray(shape.halfSide, dtype=np.float64)
    elif isinstance(shape, coal.Cylinder):
        half = np.array([shape.radius, shape.radius, shape.halfLength])
    else:
        shape.computeLocalAABB()
        half = (np.asarray(shape.aabb_local.max_) - np.asarray(shape.aabb_local.min_)) / 2
    n = np.maximum(1, np.ceil(2 * half / cell)).astype(int)
    step = 2 * half / n
    radius = float(np.linalg.norm(step) / 2)
    axes = [-half[k] + (np.arange(n[k]) + 0.5) * step[k] for k in range(3)]
    centres = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    if isinstance(shape, coal.Cylinder):  # drop cells wholly outside the round section
        keep = np.hypot(centres[:, 0], centres[:, 1]) - np.linalg.norm(step[:2]) / 2 < shape.radius
        centres = centres[keep]
    return [(c, radius) for c in centres]


def _takes_max_distance(fn: DistanceFn | None) -> bool:
    """Whether a distance function accepts the `max_distance` keyword (perception's does)."""
    if fn is None:
        return False
    try:
        return "max_distance" in inspect.signature(fn).parameters
    except (TypeError, ValueError):  # builtins without a signature
        return False


B1_BODY = Box(size=np.array(b1_model.BODY_SIZE), T_map_box=np.eye(4))
"""The B1 body as a box in `base_link` (the arm stands on its top face, 0.12 m up)."""


class ArmCollision:
    """Self- and scene-collision queries for the Z1 at joint configurations `q` (6,) rad.

    The robot's own body (`body_boxes`, poses in `base_link`, placed through the kinematics'
    `T_base_arm`) is always an obstacle for the links from the upper arm on (link00/link01 stand
    on it)."""

    def __init__(
        self, kinematics: Z1Kinematics, scene_margin: float = 0.01, body_boxes: tuple[Box, ...] = (B1_BODY,)
    ) -> None:
        self.kin = kinematics
        self.scene_margin = float(scene_margin)
        self.body_boxes = tuple(body_boxes)
        self._arm_geom = kinematics.collision_model
        self.n_arm = len(self._arm_geom.geometryObjects)
        self._self_pairs = [
            (a, b)
            for a in range(self.n_arm)
            for b in range(a + 1, self.n_arm)
            if abs(self._arm_geom.geometryObjects[a].parentJoint - self._arm_geom.geometryObjects[b].parentJoint) > 1
        ]
        self._spheres = []  # per link shape: joint, T_joint_shape, centres (M, 3), radii (M,)
        for g in self._arm_geom.geometryObjects:
            cover = _enclosing_spheres(g.geometry)
            self._spheres.append(
                (
                    g.parentJoint,
                    g.placement.homogeneous.copy(),
                    np.array([c for c, _ in cover]),
                    np.array([r for _, r in cover]),
                )
            )
        self._radii = np.concatenate([r for *_, r in self._spheres])
        self._distance: DistanceFn | None = None
        self._bounded = False
        # Beyond this (m) a map point cannot bring any sphere within the margin.
        self._decisive = float(self._radii.max()) + self.scene_margin + 1e-6
        self._build(n_scene_objects=0)
        self.scene: CollisionScene = CollisionScene()
        self.T_map_arm: Matrix4 = np.eye(4)

    def copy(self) -> "ArmCollision":
        """Same model and scene, fresh data (for another thread)."""
        other = ArmCollision(self.kin.copy(), self.scene_margin, self.body_boxes)
        other.set_scene(self.scene, self.T_map_arm)
        return other

    def _body_objects(self) -> list[pin.GeometryObject]:
        T_arm_base = invert(self.kin.T_base_arm)
        return [
            pin.GeometryObject(
                f"robot_body_{n}",
                0,
                pin.SE3(T_arm_base @ np.asarray(b.T_map_box, float)),
                coal.Box(*np.asarray(b.size, float)),
            )
            for n, b in enumerate(self.body_boxes)
        ]

    def _build(self, n_scene_objects: int, scene_objects: list[pin.GeometryObject] | None = None) -> None:
        geom = pin.GeometryModel()
        for g in self._arm_geom.geometryObjects:
            geom.addGeometryObject(g.copy())
        body = self._body_objects()
        for obj in body + list(scene_objects or []):
            geom.addGeometryObject(obj)
        for a, b in self._self_pairs:
            geom.addCollisionPair(pin.CollisionPair(a, b))
        self.n_self_pairs = len(self._self_pairs)
        on_body = [a for a in range(self.n_arm) if self._arm_geom.geometryObjects[a].parentJoint > 1]
        for s in range(self.n_arm, self.n_arm + len(body)):
            for a in on_body:
                geom.addCollisionPair(pin.CollisionPair(a, s))
        first_scene = self.n_arm + len(body)
        for s in range(first_scene, first_scene + n_scene_objects):
            for a in range(self.n_arm):
                geom.addCollisionPair(pin.CollisionPair(a, s))
        self.geom = geom
        self.geom_data = pin.GeometryData(geom)
        requests = self.geom_data.collisionRequests
        for i in range(self.n_self_pairs, len(requests)):
            requests[i].security_margin = self.scene_margin  # by index: a slice would be a copy
        self.data = self.kin.model.createData()
        # coal's dynamic AABB tree over the same objects, pairs and requests (margins
        # included): `in_collision` asks it, so only pairs whose bounding boxes (grown by the
        # margin) overlap reach the narrow phase (about 3x cheaper on a cluttered table, the
        # same answers). It leaves the other pairs' results stale: the per-pair queries below
        # run the full pass.
        self._broadphase = pin.BroadPhaseManager_DynamicAABBTreeCollisionManager(
            self.kin.model, self.geom, self.geom_data
        )

    def set_scene(self, scene: CollisionScene, T_map_arm: Matrix4) -> None:
        """Use `scene` (in `map`) with the arm's base at `T_map_arm` for scene checks."""
        T_arm_map = invert(np.asarray(T_map_arm, dtype=np.float64))
        objects: list[pin.GeometryObject] = []
        for n, b in enumerate(scene.boxes):
            T = T_arm_map @ np.asarray(b.T_map_box, dtype=np.float64)
            shape = coal.Box(*np.asarray(b.size, dtype=np.float64))
            objects.append(pin.GeometryObject(f"scene_box_{n}", 0, pin.SE3(T), shape))
        if scene.points is not None and len(scene.points):
            pts = transform_points(T_arm_map, scene.points)
            octree = coal.makeOctree(pts, scene.resolution)
            objects.append(pin.GeometryObject("scene_points", 0, pin.SE3.Identity(), octree))
        self._build(len(objects), objects)
        self._distance = scene.distance
        self._bounded = _takes_max_distance(scene.distance)
        self.scene = scene
        self.T_map_arm = np.asarray(T_map_arm, dtype=np.float64).copy()

    def _compute(self, q: NDArray[np.floating], stop_at_first: bool = False) -> bool:
        return bool(
            pin.computeCollisions(
                self.kin.model, self.data, self.geom, self.geom_data, self.kin.full_q(q), stop_at_first
            )
        )

    def colliding_pairs(self, q: NDArray[np.floating]) -> list[tuple[str, str]]:
        """Names of every colliding (link, link) or (link, scene object) pair at `q`."""
        self._compute(q)
        out = []
        for i, p in enumerate(self.geom.collisionPairs):
            if self.geom_data.collisionResults[i].isCollision():
                out.append((self.geom.geometryObjects[p.first].name, self.geom.geometryObjects[p.second].name))
        if self._distance_collides(q):
            out.append(("arm", "scene_distance"))
        return out

    def self_collision(self, q: NDArray[np.floating]) -> bool:
        """True if two non-adjacent links intersect at `q` (the body counts as scene)."""
        self._compute(q)
        return any(self.geom_data.collisionResults[i].isCollision() for i in range(self.n_self_pairs))

    def scene_collision(self, q: NDArray[np.floating]) -> bool:
        """True if a link comes within `scene_margin` of the robot body or the scene at `q`."""
        self._compute(q)
        results = self.geom_data.collisionResults
        if any(results[i].isCollision() for i in range(self.n_self_pairs, len(results))):
            return True
        return self._distance_collides(q)

    def scene_clearance(self, q: NDArray[np.floating]) -> float:
        """Least distance (m) from a link to the robot body or the scene at `q`, negative when
        they overlap (by about the depth for the distance function's spheres; coal's shapes
        report penetration as a negative distance too); inf without obstacles."""
        best = np.inf
        if len(self.geom.collisionPairs) > self.n_self_pairs:
            pin.computeDistances(self.kin.model, self.data, self.geom, self.geom_data, self.kin.full_q(q))
            results = self.geom_data.distanceResults
            best = min(float(results[i].min_distance) for i in range(self.n_self_pairs, len(results)))
        if self._distance is not None:
            centres, radii = self.link_spheres(q)
            d = np.asarray(self._distance(centres), dtype=np.float64)
            best = min(best, float(np.min(d - radii)))
        return best

    def in_collision(self, q: NDArray[np.floating]) -> bool:
        """Self- or scene-collision at `q` (one broad-phase pass, stopping at the first hit)."""
        return self.in_collision_full(self.kin.full_q(q))

    def in_collision_full(self, q_full: NDArray[np.float64]) -> bool:
        """`in_collision` for the model's 7-vector (arm joints, then the gripper angle), as
        given, unchecked: the planner's per-state fast path."""
        if pin.computeCollisions(self.kin.model, self.data, self._broadphase, q_full, True):
            return True
        return self._distance is not None and self._distance_collides(q_full[:6])

    def link_spheres(self, q: NDArray[np.floating]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Centres (M, 3) in `map` and radii (M,) of spheres enclosing the links at `q`."""
        pin.forwardKinematics(self.kin.model, self.data, self.kin.full_q(q))
        parts = []
        for joint, T_joint_shape, centres, _ in self._spheres:
            T = self.data.oMi[joint].homogeneous @ T_joint_shape
            parts.append(centres @ T[:3, :3].T + T[:3, 3])
        return transform_points(self.T_map_arm, np.concatenate(parts)), self._radii

    def _distance_collides(self, q: NDArray[np.floating]) -> bool:
        if self._distance is None:
            return False
        centres, radii = self.link_spheres(q)
        if self._bounded:
            d = np.asarray(self._distance(centres, max_distance=self._decisive), dtype=np.float64)
        else:
            d = np.asarray(self._distance(centres), dtype=np.float64)
        return bool(np.any(d < radii + self.scene_margin))
