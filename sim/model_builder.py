"""Build the MuJoCo model of a world and the robot (B1 base + Z1 arm) with `mujoco.MjSpec`.

The B1 is a planar body (slide x, slide y, hinge yaw) driven by velocity actuators, with a
vertical slide (`base_lift`) that a stiff position servo holds at the commanded body height
(the B1's force-stand posture); its body box collides with walls, furniture, objects and people. The Z1 is
the project's URDF (`drivers/data/z1.urdf`, read through `drivers.z1_model.urdf_path`) attached
on top of the body at `RobotConfig.T_base_arm`, with gravity-compensated, position-controlled
joints. Every geom carries a label (instance, object label, part label) for segmentation.

Collision groups (contype / conaffinity bits): what collides with what is one table here, so
the floor holds objects but not the base (the lift servo, not the floor, carries the body).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from drivers import b1_model, z1_model
from sim.ground_rays import GroundPlan
from sim.object_library import ResolvedObject, resolve
from sim.world_spec import GeomSpec, Receptacle, WorldSpec

# Collision category bits.
STATIC, GROUND, BASE, OBJECT, ARM, PERSON = 1, 2, 4, 8, 16, 32
_AFFINITY = {
    STATIC: 0,
    GROUND: 0,
    BASE: STATIC | OBJECT | PERSON | ARM,
    OBJECT: STATIC | GROUND | OBJECT | ARM | BASE,
    ARM: STATIC | OBJECT | PERSON,
    PERSON: 0,
}
# Geom groups (visibility classes for ray casting; every group is visible to the cameras).
GROUP_WORLD, GROUP_OBJECT, GROUP_ROBOT, GROUP_PERSON = 0, 1, 2, 3

GRIPPER_SOLREF = (0.004, 1.0)  # contact time constant (s, two physics steps) and damping ratio
WELD_SOLREF = (0.004, 1.0)
"""The grasp weld's time constant (s) and damping ratio: as stiff as the 2 ms step allows
(MuJoCo's least stable time constant is two steps). Under the default 20 ms a held object sags
about g * 0.02^2 = 4 mm in the weld, off the upper jaw of a grip across a tilted approach (a
screwdriver's grip, 1 mm off its upper jaw 0.7 s into the lift); at 4 ms, 0.2 mm."""
GRIPPER_SOLIMP = (0.95, 0.99, 0.001, 0.5, 2.0)  # MuJoCo's impedance: stiff from 1 mm in
PARK_X = 1000.0  # m: where objects wait before they appear (far beyond every camera's range)
Z1_PREFIX = "z1/"


@dataclass(frozen=True)
class RobotConfig:
    """The robot's geometry and servo gains. Lengths m, angles rad, masses kg.

    `T_base_arm` matches motion's default mount (on top of the body, 0.20 m ahead of and
    0.12 m above `base_link`); `standing_height` is the B1 body centre above the floor.
    """

    standing_height: float = b1_model.STAND_HEIGHT
    body_half_extents: tuple[float, float, float] = b1_model.BODY_HALF
    legs_half_extents: tuple[float, float, float] = b1_model.LEGS_HALF
    base_mass: float = 50.0
    T_base_arm: NDArray[np.float64] = field(default_factory=b1_model.T_base_arm)
    head_camera_pos: tuple[float, float, float] = b1_model.HEAD_CAMERA_POS
    head_camera_pitch: float = b1_model.HEAD_CAMERA_PITCH
    wrist_camera_pos: tuple[float, float, float] = b1_model.WRIST_CAMERA_POS
    wrist_camera_pitch: float = b1_model.WRIST_CAMERA_PITCH
    arm_rest: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    # Velocity servo of the planar base: force = kv * (v_target - v), clipped.
    base_kv: float = 4000.0
    base_force_limit: float = 1500.0
    base_yaw_kv: float = 600.0
    base_yaw_torque_limit: float = 400.0
    # Position servo of the body height (N/m, N s/m): sags ~1 mm under the robot's 55 kg.
    base_lift_kp: float = 5.0e5
    base_lift_kv: float = 1.2e4
    base_lift_force_limit: float = 3000.0  # N: the damping at the stand-in's 0.2 m/s is 2400 N
    # Position servos of the arm joints 1..6 and the gripper (N m / rad, N m s / rad).
    arm_kp: tuple[float, ...] = (300.0, 300.0, 300.0, 100.0, 100.0, 100.0, 40.0)
    arm_kv: tuple[float, ...] = (20.0, 20.0, 20.0, 6.0, 6.0, 6.0, 2.0)
    arm_armature: tuple[float, ...] = (0.05, 0.05, 0.05, 0.02, 0.02, 0.02, 0.01)
    gripper_max_torque: float = 10.0


def _translation(x: float, y: float, z: float) -> NDArray[np.float64]:
    T = np.eye(4)
    T[:3, 3] = [x, y, z]
    return T


@dataclass(frozen=True)
class GeomLabel:
    """What a geom belongs to: `instance` (unique name), `object_label`, `part_label`, `kind`."""

    instance: str
    object_label: str
    part_label: str
    kind: str  # "ground", "wall", "receptacle", "object", "robot", "person"


@dataclass
class BuiltModel:
    """The compiled model and the indices the world needs to run it."""

    model: mujoco.MjModel
    world: WorldSpec
    robot: RobotConfig
    geom_labels: list[GeomLabel | None]
    geom_segment: NDArray[np.int32]  # geom id -> segment id (one per instance x part), -1 none
    segment_labels: dict[int, tuple[str, str]]
    segment_instances: dict[int, str]
    objects: dict[str, ResolvedObject]
    object_body: dict[str, int]
    object_qpos: dict[str, int]  # qpos address of each object's free joint
    object_weld: dict[str, int]  # equality id of each object's grasp weld
    object_home: dict[str, tuple[NDArray[np.float64], NDArray[np.float64]]]  # pos, quat (w x y z)
    hidden_objects: dict[str, float]  # name -> appear time, s
    people_mocap: dict[str, int]
    base_body: int
    base_qpos: NDArray[np.int64]  # qpos addresses of x, y, yaw
    base_dof: NDArray[np.int64]
    base_actuators: NDArray[np.int64]
    lift_qpos: int  # qpos address of the body height (m from standing height)
    lift_dof: int
    lift_actuator: int
    base_geoms: NDArray[np.int64]
    arm_qpos: NDArray[np.int64]  # joints 1..6 then gripper
    arm_dof: NDArray[np.int64]
    arm_actuators: NDArray[np.int64]
    arm_geoms: NDArray[np.int64]
    jaw_geoms: tuple[int, int]  # (stator jaw, moving jaw)
    gripper_body: int  # gripperStator: the body grasped objects are welded to
    tcp_body: int
    last_link_body: int
    head_camera_body: int
    T_body_head: NDArray[np.float64]
    T_body_wrist: NDArray[np.float64]


def _quat_z(yaw: float) -> list[float]:
    return [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]


def _quat_euler_deg(euler: tuple[float, float, float]) -> list[float]:
    x, y, z, w = Rotation.from_euler("XYZ", euler, degrees=True).as_quat()  # MJCF's intrinsic xyz
    return [w, x, y, z]


_GEOM_TYPE = {
    "box": mujoco.mjtGeom.mjGEOM_BOX,
    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
    "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
    "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
    "ellipsoid": mujoco.mjtGeom.mjGEOM_ELLIPSOID,
}


def _volume(g: GeomSpec) -> float:
    s = g.size
    if g.type == "box":
        return 8 * s[0] * s[1] * s[2]
    if g.type == "cylinder":
        return math.pi * s[0] ** 2 * 2 * s[1]
    if g.type == "capsule":
        return math.pi * s[0] ** 2 * 2 * s[1] + 4 / 3 * math.pi * s[0] ** 3
    if g.type == "sphere":
        return 4 / 3 * math.pi * s[0] ** 3
    return 4 / 3 * math.pi * s[0] * s[1] * s[2]


def _default_rgba(name: str) -> tuple[float, float, float, float]:
    # Stable per-name colour (hash() is salted per process, so not that).
    h = sum((i + 1) * ord(c) for i, c in enumerate(name))
    rng = np.random.default_rng(h)
    r, g, b = rng.uniform(0.2, 0.9, 3)
    return (float(r), float(g), float(b), 1.0)


class _Builder:
    def __init__(self, world: WorldSpec, robot: RobotConfig) -> None:
        self.world = world
        self.robot = robot
        self.spec = mujoco.MjSpec()
        self.spec.modelname = world.name
        self.spec.compiler.degree = False
        opt = self.spec.option
        opt.timestep = 0.002
        opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        # Objects resting on furniture fall asleep (their contacts drop out of the solver): this
        # is most of the physics cost otherwise. Touch, qpos changes and welds wake them.
        opt.enableflags |= int(mujoco.mjtEnableBit.mjENBL_SLEEP)
        self.labels: dict[str, GeomLabel] = {}  # geom name -> label
        self._n = 0

    # -- helpers ---------------------------------------------------------------------------
    def geom(self, body, label: GeomLabel, category: int, group: int, **kw) -> mujoco.MjsGeom:  # type: ignore[no-untyped-def]
        self._n += 1
        name = f"{label.instance}/{label.part_label}/{self._n}"
        g = body.add_geom(name=name, **kw)
        g.contype = category
        g.conaffinity = _AFFINITY[category]
        g.group = group
        self.labels[name] = label
        return g

    # -- the world -------------------------------------------------------------------------
    def ground(self) -> None:
        wb = self.spec.worldbody
        base_label = "ground" if self.world.outdoor else "floor"
        self.geom(
            wb,
            GeomLabel("ground", base_label, base_label, "ground"),
            GROUND,
            GROUP_WORLD,
            type=mujoco.mjtGeom.mjGEOM_PLANE,
            size=[0, 0, 1],
            rgba=[0.6, 0.6, 0.6, 1],
            friction=[1.0, 0.005, 0.0001],
        )
        colours = {
            "floor": (0.72, 0.7, 0.66),
            "lawn": (0.25, 0.55, 0.2),
            "road": (0.3, 0.3, 0.32),
            "carpet": (0.45, 0.35, 0.5),
            "tile": (0.85, 0.85, 0.82),
            "sidewalk": (0.65, 0.65, 0.62),
            "rug": (0.6, 0.3, 0.25),
            "gravel": (0.55, 0.52, 0.48),
            "flower bed": (0.45, 0.3, 0.2),
        }
        for i, r in enumerate(self.world.regions):
            rgba = list(r.rgba) if r.rgba else [*colours[r.label], 1.0]
            cx, cy = (r.min[0] + r.max[0]) / 2, (r.min[1] + r.max[1]) / 2
            # Later regions lie a millimetre higher, so a ray meets the one painted last.
            g = self.geom(
                wb,
                GeomLabel(f"region{i}", r.label, r.label, "ground"),
                GROUND,
                GROUP_WORLD,
                type=mujoco.mjtGeom.mjGEOM_BOX,
                pos=[cx, cy, 0.001 * (i + 1)],
                size=[(r.max[0] - r.min[0]) / 2, (r.max[1] - r.min[1]) / 2, 0.0005],
                rgba=rgba,
            )
            g.contype = g.conaffinity = 0

    def walls(self) -> None:
        wb = self.spec.worldbody
        for i, wall in enumerate(self.world.walls):
            (x0, y0), (x1, y1) = wall.start, wall.end
            length = wall.length
            ux, uy = (x1 - x0) / length, (y1 - y0) / length
            yaw = math.atan2(uy, ux)
            cuts = sorted((d.at - d.width / 2, d.at + d.width / 2) for d in wall.doorways)
            s = 0.0
            for lo, hi in [*cuts, (length, length)]:
                if lo - s > 1e-3:
                    # Half a thickness past the wall's own ends closes the corners; doorway edges
                    # are not extended, so a doorway is as wide as its file says.
                    a = s - (wall.thickness / 2 if s < 1e-9 else 0.0)
                    b = lo + (wall.thickness / 2 if lo >= length - 1e-9 else 0.0)
                    mid = (a + b) / 2
                    self.geom(
                        wb,
                        GeomLabel(f"wall{i}", "wall", "wall", "wall"),
                        STATIC,
                        GROUP_WORLD,
                        type=mujoco.mjtGeom.mjGEOM_BOX,
                        pos=[x0 + ux * mid, y0 + uy * mid, wall.height / 2],
                        quat=_quat_z(yaw),
                        size=[(b - a) / 2, wall.thickness / 2, wall.height / 2],
                        rgba=list(wall.rgba),
                    )
                s = hi

    def receptacle(self, r: Receptacle) -> None:
        body = self.spec.worldbody.add_body(
            name=f"rec/{r.name}", pos=[r.pose[0], r.pose[1], 0.0], quat=_quat_z(math.radians(r.pose[2]))
        )
        L, D, H = r.size
        rgba = list(r.rgba)
        darker = [c * 0.7 for c in rgba[:3]] + [1.0]

        def box(part: str, center, half, colour=rgba) -> None:  # type: ignore[no-untyped-def]
            self.geom(
                body,
                GeomLabel(r.name, r.label, part, "receptacle"),
                STATIC,
                GROUP_WORLD,
                type=mujoco.mjtGeom.mjGEOM_BOX,
                pos=list(center),
                size=list(half),
                rgba=colour,
            )

        top_t = 0.03
        if r.kind in ("table", "desk", "bench", "cart"):
            box("top", (0, 0, H - top_t / 2), (L / 2, D / 2, top_t / 2))
            leg = 0.025
            for sx in (-1, 1):
                for sy in (-1, 1):
                    box(
                        "leg",
                        (sx * (L / 2 - leg * 2), sy * (D / 2 - leg * 2), (H - top_t) / 2),
                        (leg, leg, (H - top_t) / 2),
                        darker,
                    )
            if r.kind == "cart":
                box("shelf", (0, 0, 0.2), (L / 2 - 0.02, D / 2 - 0.02, 0.01), darker)
        elif r.kind == "car_trunk":
            # The trunk (rear, +x) and the bonnet are at the top height; the cabin rises between.
            clearance, trunk = 0.25, min(1.3, L * 0.35)
            box("trunk", (L / 2 - trunk / 2, 0, (H + clearance) / 2), (trunk / 2, D / 2, (H - clearance) / 2))
            box("body", (-trunk / 2, 0, (H + clearance) / 2), ((L - trunk) / 2, D / 2, (H - clearance) / 2))
            cabin = L - trunk - 1.0
            box(
                "cabin", (L / 2 - trunk - cabin / 2, 0, H + 0.28), (cabin / 2, D / 2 - 0.08, 0.28), [0.6, 0.7, 0.8, 1.0]
            )
            for sx in (-1, 1):
                for sy in (-1, 1):
                    self.geom(
                        body,
                        GeomLabel(r.name, r.label, "wheel", "receptacle"),
                        STATIC,
                        GROUP_WORLD,
                        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                        pos=[sx * (L / 2 - 0.7), sy * (D / 2 - 0.12), 0.3],
                        quat=_quat_euler_deg((90, 0, 0)),
                        size=[0.3, 0.1],
                        rgba=[0.1, 0.1, 0.1, 1],
                    )
        else:  # counter, cabinet, shelf: a solid block with a top
            box("body", (0, 0, (H - top_t) / 2), (L / 2, D / 2, (H - top_t) / 2), darker)
            box("top", (0, 0, H - top_t / 2), (L / 2, D / 2, top_t / 2))

    def objects(self) -> dict[str, tuple]:  # type: ignore[type-arg]
        out = {}
        parked = 0
        for spec_obj in self.world.objects:
            obj = resolve(spec_obj, _default_rgba)
            if spec_obj.on is not None:
                r = self.world.receptacle(spec_obj.on)
                ryaw = math.radians(r.pose[2])
                c, s = math.cos(ryaw), math.sin(ryaw)
                dx, dy = spec_obj.at
                pos = np.array([r.pose[0] + c * dx - s * dy, r.pose[1] + s * dx + c * dy, r.size[2] + 0.0005])
                yaw = ryaw + math.radians(spec_obj.yaw)
            else:
                assert spec_obj.pose is not None
                pos = np.array([spec_obj.pose[0], spec_obj.pose[1], 0.0005])
                yaw = math.radians(spec_obj.pose[2])
            quat = np.array(_quat_z(yaw))
            start = pos
            if spec_obj.appear_at is not None and spec_obj.appear_at > 0:
                start = np.array([PARK_X + 3.0 * parked, PARK_X, 0.0005])
                parked += 1
            body = self.spec.worldbody.add_body(name=f"obj/{obj.name}", pos=list(start), quat=list(quat))
            body.add_freejoint(name=f"obj/{obj.name}")
            total = sum(_volume(g) for g in obj.geoms)
            for g in obj.geoms:
                self.geom(
                    body,
                    GeomLabel(obj.name, obj.label, g.part, "object"),
                    OBJECT,
                    GROUP_OBJECT,
                    type=_GEOM_TYPE[g.type],
                    size=list(g.size) + [0.0] * (3 - len(g.size)),
                    pos=list(g.pos),
                    quat=_quat_euler_deg(g.euler),
                    rgba=list(g.rgba or (0.7, 0.7, 0.7, 1)),
                    mass=obj.mass * _volume(g) / total,
                    friction=[1.0, 0.01, 0.001],
                    condim=4,
                )
            eq = self.spec.add_equality(
                name=f"grasp/{obj.name}",
                type=mujoco.mjtEq.mjEQ_WELD,
                objtype=mujoco.mjtObj.mjOBJ_BODY,
                name1=f"{Z1_PREFIX}gripperStator",
                name2=f"obj/{obj.name}",
            )
            eq.solref = list(WELD_SOLREF)
            eq.active = False
            out[obj.name] = (obj, pos, quat, spec_obj.appear_at)
        return out

    def people(self) -> None:
        for p in self.world.people:
            x, y = p.waypoints[0]
            body = self.spec.worldbody.add_body(name=f"person/{p.name}", pos=[x, y, 0.0], mocap=True)
            torso_half = (p.height - 0.25 - 2 * p.radius) / 2
            self.geom(
                body,
                GeomLabel(p.name, "person", "body", "person"),
                PERSON,
                GROUP_PERSON,
                type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                pos=[0, 0, p.radius + torso_half],
                size=[p.radius, torso_half, 0],
                rgba=[0.3, 0.35, 0.6, 1],
            )
            self.geom(
                body,
                GeomLabel(p.name, "person", "head", "person"),
                PERSON,
                GROUP_PERSON,
                type=mujoco.mjtGeom.mjGEOM_SPHERE,
                pos=[0, 0, p.height - 0.12],
                size=[0.11, 0, 0],
                rgba=[0.85, 0.7, 0.6, 1],
            )

    # -- the robot -------------------------------------------------------------------------
    def robot_body(self) -> None:
        rc = self.robot
        base = self.spec.worldbody.add_body(name="base_link", pos=[0, 0, rc.standing_height])
        base.gravcomp = 1.0  # the legs carry the body: the lift servo only moves it
        for name, jtype, axis in (
            ("base_x", mujoco.mjtJoint.mjJNT_SLIDE, [1, 0, 0]),
            ("base_y", mujoco.mjtJoint.mjJNT_SLIDE, [0, 1, 0]),
            ("base_yaw", mujoco.mjtJoint.mjJNT_HINGE, [0, 0, 1]),
        ):
            base.add_joint(name=name, type=jtype, axis=axis)
        lo, hi = b1_model.BODY_HEIGHT_RANGE
        base.add_joint(name="base_lift", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 0, 1], range=[lo, hi],
                       limited=True)  # fmt: skip
        bh, lh = rc.body_half_extents, rc.legs_half_extents
        # The legs' box reaches down to 4 cm above the floor at the tallest stance (and below the
        # floor, which the base does not touch, at lower ones): the legs stretch, they do not float.
        lh = (lh[0], lh[1], lh[2] + hi / 2)
        legs_z = -rc.standing_height + 0.04 + lh[2] - hi
        self.geom(
            base,
            GeomLabel("robot", "robot", "body", "robot"),
            BASE,
            GROUP_ROBOT,
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=list(bh),
            rgba=[0.2, 0.2, 0.22, 1],
            mass=rc.base_mass * 0.8,
        )
        self.geom(
            base,
            GeomLabel("robot", "robot", "legs", "robot"),
            BASE,
            GROUP_ROBOT,
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=[0, 0, legs_z],
            size=list(lh),
            rgba=[0.25, 0.25, 0.27, 1],
            mass=rc.base_mass * 0.2,
        )
        for name, joint, kv, limit in (
            ("base_vx", "base_x", rc.base_kv, rc.base_force_limit),
            ("base_vy", "base_y", rc.base_kv, rc.base_force_limit),
            ("base_wz", "base_yaw", rc.base_yaw_kv, rc.base_yaw_torque_limit),
        ):
            a = self.spec.add_actuator(name=name, target=joint, trntype=mujoco.mjtTrn.mjTRN_JOINT)
            a.set_to_velocity(kv=kv)
            a.forcelimited = True
            a.forcerange = [-limit, limit]
        lift = self.spec.add_actuator(name="base_lift", target="base_lift", trntype=mujoco.mjtTrn.mjTRN_JOINT)
        lift.set_to_position(kp=rc.base_lift_kp, kv=rc.base_lift_kv)
        lift.forcelimited = True  # a body lifted into a table top presses on it with at most this
        lift.forcerange = [-rc.base_lift_force_limit, rc.base_lift_force_limit]

        z1 = mujoco.MjSpec.from_file(str(z1_model.urdf_path()))
        for g in list(z1.geoms):
            if g.contype == 0:  # URDF visuals duplicate the collision shapes: rays need one copy
                z1.delete(g)
        T = rc.T_base_arm
        qx, qy, qz, qw = Rotation.from_matrix(T[:3, :3]).as_quat()
        frame = base.add_frame(pos=list(T[:3, 3]), quat=[qw, qx, qy, qz])
        frame.attach_body(z1.body(z1_model.BASE_LINK), Z1_PREFIX, "")
        joints = [*z1_model.ARM_JOINTS, z1_model.GRIPPER_JOINT]
        for i, jn in enumerate(joints):
            j = self.spec.joint(Z1_PREFIX + jn)
            j.armature = rc.arm_armature[i]
            a = self.spec.add_actuator(name=f"act/{jn}", target=Z1_PREFIX + jn, trntype=mujoco.mjtTrn.mjTRN_JOINT)
            a.set_to_position(kp=rc.arm_kp[i], kv=rc.arm_kv[i])
            effort = rc.gripper_max_torque if jn == z1_model.GRIPPER_JOINT else z1_model.JOINT_LIMITS[jn].effort
            a.forcelimited = True
            a.forcerange = [-effort, effort]
        # The arm's base links sit on the body; from link02 on, the arm can hit its own base.
        for link in ("link00", "link01"):
            ex = self.spec.add_exclude()
            ex.bodyname1, ex.bodyname2 = "base_link", Z1_PREFIX + link
        for b in self.spec.bodies:
            if b.name.startswith(Z1_PREFIX):
                b.gravcomp = 1.0  # the real Z1 controller compensates gravity; our servos are PD only
        for g in self.spec.geoms:
            if g.name == "" and g.parent.name.startswith(Z1_PREFIX):
                link = g.parent.name[len(Z1_PREFIX) :]
                part = "gripper" if link.startswith("gripper") else "arm"
                self._n += 1
                g.name = f"robot/{link}/{self._n}"
                g.contype = ARM
                g.conaffinity = _AFFINITY[ARM]
                g.group = GROUP_ROBOT
                g.friction = [1.5, 0.01, 0.001]
                g.condim = 4
                if part == "gripper":
                    # Stiff jaw contacts (their parameters win over the object's by priority):
                    # with MuJoCo's default soft contact a squeezing jaw sinks 10-15 mm into a
                    # light object, far past any real gripper pad.
                    g.priority = 1
                    g.solref = list(GRIPPER_SOLREF)
                    g.solimp = list(GRIPPER_SOLIMP)
                self.labels[g.name] = GeomLabel("robot", "robot", part, "robot")

    def build(self) -> BuiltModel:
        self.ground()
        self.walls()
        for r in self.world.receptacles:
            self.receptacle(r)
        self.robot_body()  # before objects: their grasp welds name the gripper body
        placed = self.objects()
        self.people()
        m = self.spec.compile()
        return self._index(m, placed)

    def _index(self, m: mujoco.MjModel, placed: dict) -> BuiltModel:  # type: ignore[type-arg]
        rc = self.robot
        labels: list[GeomLabel | None] = [None] * m.ngeom
        for name, lab in self.labels.items():
            labels[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)] = lab

        def bid(name: str) -> int:
            return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)

        def jid(name: str) -> int:
            return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)

        def aid(name: str) -> int:
            return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, name)

        arm_joint_ids = [jid(Z1_PREFIX + n) for n in (*z1_model.ARM_JOINTS, z1_model.GRIPPER_JOINT)]
        stator, mover = bid(Z1_PREFIX + "gripperStator"), bid(Z1_PREFIX + "gripperMover")
        # The jaws: the stator's forward-most geom and the mover's geom.
        stator_geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] == stator]
        stator_jaw = max(stator_geoms, key=lambda g: m.geom_pos[g][0])
        mover_jaw = next(g for g in range(m.ngeom) if m.geom_bodyid[g] == mover)
        for g in (stator_jaw, mover_jaw):
            labels[g] = GeomLabel("robot", "robot", "jaw", "robot")
        segment_of: dict[tuple[str, str], int] = {}
        geom_segment = np.full(m.ngeom, -1, dtype=np.int32)
        seg_labels: dict[int, tuple[str, str]] = {}
        seg_inst: dict[int, str] = {}
        for gid, lab in enumerate(labels):
            if lab is None:
                continue
            key = (lab.instance, lab.part_label)
            if key not in segment_of:
                segment_of[key] = len(segment_of)
                seg_labels[segment_of[key]] = (lab.object_label, lab.part_label)
                seg_inst[segment_of[key]] = lab.instance
            geom_segment[gid] = segment_of[key]

        base = bid("base_link")
        arm_bodies = {b for b in range(m.nbody) if m.body(b).name.startswith(Z1_PREFIX)}

        def camera_T(pos: tuple[float, float, float], pitch: float) -> NDArray[np.float64]:
            # Optical frame (z fwd, x right, y down) from a body frame looking along its x axis.
            R_body_opt = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
            R_pitch = Rotation.from_euler("y", pitch).as_matrix()
            T = np.eye(4)
            T[:3, :3] = R_pitch @ R_body_opt
            T[:3, 3] = pos
            return T

        objects = {name: v[0] for name, v in placed.items()}
        return BuiltModel(
            model=m,
            world=self.world,
            robot=rc,
            geom_labels=labels,
            geom_segment=geom_segment,
            segment_labels=seg_labels,
            segment_instances=seg_inst,
            objects=objects,
            object_body={n: bid(f"obj/{n}") for n in objects},
            object_qpos={n: int(m.jnt_qposadr[jid(f"obj/{n}")]) for n in objects},
            object_weld={n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, f"grasp/{n}") for n in objects},
            object_home={n: (v[1], v[2]) for n, v in placed.items()},
            hidden_objects={n: float(v[3]) for n, v in placed.items() if v[3] is not None and v[3] > 0},
            people_mocap={p.name: int(m.body_mocapid[bid(f"person/{p.name}")]) for p in self.world.people},
            base_body=base,
            base_qpos=np.array([m.jnt_qposadr[jid(n)] for n in ("base_x", "base_y", "base_yaw")]),
            base_dof=np.array([m.jnt_dofadr[jid(n)] for n in ("base_x", "base_y", "base_yaw")]),
            base_actuators=np.array([aid(n) for n in ("base_vx", "base_vy", "base_wz")]),
            lift_qpos=int(m.jnt_qposadr[jid("base_lift")]),
            lift_dof=int(m.jnt_dofadr[jid("base_lift")]),
            lift_actuator=aid("base_lift"),
            base_geoms=np.array([g for g in range(m.ngeom) if m.geom_bodyid[g] == base]),
            arm_qpos=np.array([m.jnt_qposadr[j] for j in arm_joint_ids]),
            arm_dof=np.array([m.jnt_dofadr[j] for j in arm_joint_ids]),
            arm_actuators=np.array([aid(f"act/{n}") for n in (*z1_model.ARM_JOINTS, z1_model.GRIPPER_JOINT)]),
            arm_geoms=np.array([g for g in range(m.ngeom) if m.geom_bodyid[g] in arm_bodies]),
            jaw_geoms=(stator_jaw, mover_jaw),
            gripper_body=stator,
            tcp_body=bid(Z1_PREFIX + z1_model.TCP_FRAME),
            last_link_body=stator,
            head_camera_body=base,
            T_body_head=camera_T(rc.head_camera_pos, rc.head_camera_pitch),
            T_body_wrist=camera_T(rc.wrist_camera_pos, rc.wrist_camera_pitch),
        )


def build_model(world: WorldSpec, robot: RobotConfig | None = None) -> BuiltModel:
    """Compile `world` with the robot into a MuJoCo model plus the labels and indices around it."""
    return _Builder(world, robot or RobotConfig()).build()


@dataclass(frozen=True)
class StaticScene:
    """The world's fixed geometry (ground, regions, walls, receptacles) as a model of its own.

    Built by the same code, in the same order, as those geoms of the full model, so each has the
    same pose bit for bit (tested). Cameras cast the rays that cannot meet anything movable
    against it: `mj_multiRay` tests every body of a model for every ray, and this model has 5-10
    bodies where the full one has 25 or more. Its ground geoms sit in `RAY_SKIP_GROUP`: cameras
    skip them with `ray_groups` and intersect `ground` in closed form instead
    (`sim.ground_rays`). `full_geom[i]` is static geom i's id in the full model; `data` holds its
    (never changing) poses.
    """

    model: mujoco.MjModel
    data: mujoco.MjData
    full_geom: NDArray[np.int32]
    ground: GroundPlan
    ray_groups: NDArray[np.uint8]


RAY_SKIP_GROUP = 5  # the static scene's ground geoms: in the model (and its poses), not cast


def build_static_scene(built: BuiltModel) -> StaticScene:
    """The fixed part of `built`'s world, with each geom's id in `built.model`."""
    b = _Builder(built.world, built.robot)
    b.ground()
    b.walls()
    for r in built.world.receptacles:
        b.receptacle(r)
    m = b.spec.compile()
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    full = built.model
    ids = np.array(
        [mujoco.mj_name2id(full, mujoco.mjtObj.mjOBJ_GEOM, m.geom(g).name) for g in range(m.ngeom)], dtype=np.int32
    )
    if min(ids, default=0) < 0:
        raise RuntimeError("build_static_scene: a static geom is missing from the full model")
    ground = [g for g in range(m.ngeom) if b.labels[m.geom(g).name].kind == "ground"]
    m.geom_group[ground] = RAY_SKIP_GROUP
    groups = np.ones(6, dtype=np.uint8)
    groups[RAY_SKIP_GROUP] = 0
    return StaticScene(model=m, data=d, full_geom=ids, ground=GroundPlan.from_model(m, ground, ids), ray_groups=groups)
