"""The running simulation: MuJoCo physics of one world with the robot, people and scene changes.

`SimWorld.step(dt)` advances physics in 2 ms steps. Before each step it turns the base's
body-frame velocity command into the world-frame actuator targets, moves people along their
waypoints, and brings in objects whose time has come; after it, it updates the grasp.

Grasping (documented deviation from pure contact physics): MuJoCo's soft contacts let a
friction-only pinch slowly slip, so a held object is carried by a weld constraint between the
gripper and the object at their relative pose, as stiff as the 2 ms step allows
(`sim.model_builder.WELD_SOLREF`: a softer one let a held part sag off its upper jaw). The weld
is switched on only for a real pinch (`sim.pinch`): while the gripper is commanded closed
beyond where it stands and has stopped closing (it squeezes), each jaw presses the object with
its gripping face, the two contact normals oppose along the jaws' closing axis, and the object
lies between the faces; and all of that holds for `SQUEEZE_STEPS` physics steps in a row. A jaw
tip on a top face, one jaw on a handle and the other on the body, a face brushed in passing:
none of these is welded. While the weld is on, the gripper joint's closing limit is moved to
where the jaws met the object (a one-sided joint limit; opening stays free), so the servo's
torque shows the squeeze. The pinch
is lost, the weld released and the object dropped, when the gripper is commanded open past the
position where it grasped, opens by itself past it, or a jaw is more than `LOSS_DISTANCE` off
the object for `LOSS_STEPS` steps. Each jaw's contact at the weld (part, point, normal) and the
pinch angle are recorded in `Grasp`.

Joint torques (`arm_tau`) are what the Z1's motors deliver: the servo's actuator force plus the
gravity compensation the real controller adds (MuJoCo's `qfrc_gravcomp` on the arm's bodies), so
they carry the arm's gravity load, and a held object's weight through the servos' PD terms.

Faults for tests: with `slip_grasps = True` a closing grasp does not take: the object stops
colliding with the arm until the gripper opens again, so it drops out of the jaws;
`release_grasp()` does the same to whatever is held, now.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import mujoco
import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from sim.model_builder import ARM, BuiltModel, RobotConfig, StaticScene, build_model, build_static_scene
from sim.pinch import JawBox, JawContact, Pinch, find_pinch
from sim.world_spec import Person, WorldSpec

CLOSING_MARGIN = 0.02  # rad: the gripper counts as closing while its target is this far beyond q
RELEASE_MARGIN = 0.08  # rad: opening this far past the grasp position releases the weld
STALL_SPEED = 0.15  # rad/s: a gripper closing slower than this has stopped on what it holds
SQUEEZE_STEPS = 10  # physics steps (20 ms) a pinch must hold while squeezing before it welds
LOSS_STEPS = 10  # physics steps (20 ms) a jaw may be off a held object before the pinch is lost
LOSS_DISTANCE = 0.001
"""m: a jaw farther than this from the held object is off it; nearer, it is on it, touching or
not. Once welded, the servo's squeeze goes into the moved closing limit and the object's weight
into the weld, so the contacts carry little and their penetration can relax to zero and flicker
(0.00-0.05 mm off) while the jaws stay on the object. A real gripper's pads, squeezed by its
servo, follow the object by about a millimetre; a part that really leaves a jaw (pulled out,
pushed by a collision) goes far past it (tests/sim/test_sim_physics.py tries both)."""
CONTACT_LOG_EVERY = 5  # physics steps between looks at the robot's contacts (10 ms)


@dataclass(frozen=True)
class Grasp:
    """What the gripper holds and how: the object's instance and label, the parts both jaws
    pinch (`parts`), every part either jaw touched, each jaw's contact at the weld and the angle
    between their normals (degrees), and the weld's time (s)."""

    instance: str
    object_label: str
    parts: tuple[str, ...]
    time: float
    touched_parts: tuple[str, ...] = ()
    fixed_contact: JawContact | None = None
    moving_contact: JawContact | None = None
    pinch_angle_deg: float = 0.0


@dataclass(frozen=True)
class Contact:
    """The onset of a contact between a robot part and something in the world, at `time` s."""

    time: float
    robot_part: str  # "base" or "arm"
    instance: str
    object_label: str


def _pose_matrix(pos: NDArray[np.float64], mat: NDArray[np.float64]) -> NDArray[np.float64]:
    T = np.eye(4)
    T[:3, :3] = np.asarray(mat).reshape(3, 3)
    T[:3, 3] = pos
    return T


@lru_cache(maxsize=256)
def _walk(p: Person) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """A person's path as points, cumulative lengths (m) and total length (looped if `loop`)."""
    pts = np.array(p.waypoints, dtype=np.float64).reshape(-1, 2)
    if p.loop and len(pts) > 1:
        pts = np.vstack([pts, pts[:1]])
    lengths = np.linalg.norm(np.diff(pts, axis=0), axis=1) if len(pts) > 1 else np.zeros(0)
    cumulative = np.concatenate([[0.0], np.cumsum(lengths)])
    return pts, cumulative, float(cumulative[-1])


PERSON_GIVE_WAY = 0.15
"""A walking person waits rather than come nearer than this (m, body edge to body edge) to the robot."""


def person_position(p: Person, t: float) -> tuple[float, float, float]:
    """(x, y, heading rad) of a person at walking time `t` s along their waypoints at constant
    speed (the world's time, unless they have waited for the robot: `SimWorld.person_positions`)."""
    pts, cumulative, total = _walk(p)
    if total < 1e-9:
        return float(pts[0][0]), float(pts[0][1]), 0.0
    s = max(0.0, t - p.start_time) * p.speed
    s = s % total if p.loop else min(s, total)
    # The segment holding arc length s (the last one at the very end of an open path).
    i = min(int(np.searchsorted(cumulative, s, side="right")) - 1, len(pts) - 2)
    while cumulative[i + 1] - cumulative[i] <= 0 and i > 0:  # skip zero-length segments
        i -= 1
    a, b = pts[i], pts[i + 1]
    seg = cumulative[i + 1] - cumulative[i]
    f = (s - cumulative[i]) / seg if seg > 0 else 0.0
    x, y = a + min(max(f, 0.0), 1.0) * (b - a)
    return float(x), float(y), math.atan2(b[1] - a[1], b[0] - a[0])


def _as_slice(index: NDArray[np.int64]) -> "slice | NDArray[np.int64]":
    """`index` as a slice when it is a run of consecutive addresses, else itself."""
    i = [int(v) for v in index]
    if i and i == list(range(i[0], i[0] + len(i))):
        return slice(i[0], i[0] + len(i))
    return index


class SimWorld:
    """Physics of one world with the robot. Time is `self.time` s, advanced only by `step`."""

    def __init__(self, world: WorldSpec, robot: RobotConfig | None = None) -> None:
        self.spec = world
        self.built: BuiltModel = build_model(world, robot)
        self.model = self.built.model
        self.data = mujoco.MjData(self.model)
        self.timestep = float(self.model.opt.timestep)
        self._base_cmd = (0.0, 0.0, 0.0)  # plain floats: set and read every 2 ms cycle
        self._lift_cmd = 0.0  # body height target, m from standing height
        self._arm_target = np.zeros(7)
        self._slipping: str | None = None
        jnt = self.model.dof_jntid[self.built.arm_dof]
        # The joint ranges as built; the gripper's closing limit moves while a grasp holds.
        self._arm_range = self.model.jnt_range[jnt].copy()
        self._gripper_joint = int(jnt[6])
        self._static_scene: StaticScene | None = None
        # The robot's state is read every 2 ms cycle: slices (views) where the addresses run on,
        # which numpy indexes several times faster than index arrays.
        b = self.built
        self._base_q, self._base_v = _as_slice(b.base_qpos), _as_slice(b.base_dof)
        self._base_yaw = int(b.base_qpos[2])
        self._arm_q, self._arm_v, self._arm_act = (
            _as_slice(b.arm_qpos),
            _as_slice(b.arm_dof),
            _as_slice(b.arm_actuators),
        )
        self._base_act = _as_slice(b.base_actuators)
        self._lift_q, self._lift_act = b.lift_qpos, b.lift_actuator
        self._grip_q, self._grip_v = int(b.arm_qpos[6]), int(b.arm_dof[6])
        # The MjData arrays as numpy views, taken once: each attribute read of `self.data` builds
        # a new array object (about a microsecond), and the step reads them every 2 ms. MjData
        # never reallocates them (`reset` resets in place), so the views stay valid.
        self._qpos, self._qvel, self._ctrl = self.data.qpos, self.data.qvel, self.data.ctrl
        self._actuator_force, self._qfrc_gravcomp = self.data.actuator_force, self.data.qfrc_gravcomp
        self._index_geoms()
        self.reset()

    def _index_geoms(self) -> None:
        """Lookup tables over geoms that never change: whose they are, which are the robot's."""
        b, m = self.built, self.model
        self._object_geoms = {
            name: np.array([g for g in range(m.ngeom) if m.geom_bodyid[g] == body])
            for name, body in b.object_body.items()
        }
        self._is_base_geom = np.zeros(m.ngeom, dtype=bool)
        self._is_base_geom[b.base_geoms] = True
        self._is_arm_geom = np.zeros(m.ngeom, dtype=bool)
        self._is_arm_geom[b.arm_geoms] = True
        self._is_robot_geom = self._is_base_geom | self._is_arm_geom
        self._geom_object = np.full(m.ngeom, "", dtype=object)
        self._instance_label: dict[str, str] = {}
        for gid, lab in enumerate(b.geom_labels):
            if lab is not None and lab.kind in ("object", "receptacle", "wall", "person"):
                self._geom_object[gid] = lab.instance
                self._instance_label[lab.instance] = lab.object_label
        # The arm hitting the B1's own body is a contact with "robot".
        self._geom_object[b.base_geoms] = "robot"
        self._instance_label["robot"] = "robot"

    # -- lifecycle -------------------------------------------------------------------------
    def reset(self) -> None:
        """Back to the world's initial state: robot at its start, arm at rest, objects home."""
        b, m, d = self.built, self.model, self.data
        mujoco.mj_resetData(m, d)
        x, y, yaw_deg = self.spec.robot_start
        d.qpos[b.base_qpos] = [x, y, math.radians(yaw_deg)]
        rest = np.array(list(b.robot.arm_rest) + [0.0])
        d.qpos[b.arm_qpos] = rest
        self._arm_target = rest.copy()
        d.ctrl[b.arm_actuators] = rest
        self._base_cmd = (0.0, 0.0, 0.0)
        self._lift_cmd = 0.0
        m.eq_active0[:] = 0
        d.eq_active[:] = 0
        m.jnt_range[self._gripper_joint] = self._arm_range[6]
        self.time = 0.0
        self.slip_grasps = False
        if self._slipping is not None:
            self._end_slip()
        self._slip_saved: tuple[NDArray[np.int32], NDArray[np.int32]] | None = None
        self._steps = 0
        self.grasp: Grasp | None = None
        self._grasp_q = 0.0
        self._squeeze: dict[str, int] = {}  # instance -> physics steps pinched while squeezing
        self._jaw_off = 0  # physics steps a jaw has been off the held object
        self._appeared = {name: False for name in b.hidden_objects}
        self._next_appearance = min(b.hidden_objects.values(), default=math.inf)
        self._touching: set[tuple[str, str]] = set()
        self.contacts: list[Contact] = []
        # Each person's own walking clock (s): it stands still while they give way to the robot.
        self._walk_clock = {p.name: 0.0 for p in self.spec.people}
        self._move_people()
        mujoco.mj_forward(m, d)
        self._jaw_face_sign = self._face_signs()

    # -- commands (used by the plants) -----------------------------------------------------
    def command_base(self, vx: float, vy: float, wz: float) -> None:
        """Body-frame velocity target, m/s, m/s, rad/s."""
        self._base_cmd = (float(vx), float(vy), float(wz))

    def command_body_height(self, dz: float) -> None:
        """Body height target, m from standing height (clipped to the lift joint's range)."""
        lo, hi = self.model.jnt_range[self.model.actuator_trnid[self._lift_act, 0]]
        self._lift_cmd = min(max(float(dz), float(lo)), float(hi))

    def command_arm(self, q: NDArray[np.float64]) -> None:
        """Position targets: joints 1..6 then the gripper, rad (clipped to the joint ranges)."""
        lo, hi = self._arm_range[:, 0], self._arm_range[:, 1]
        self._arm_target = np.clip(np.asarray(q, dtype=np.float64), lo, hi)

    # -- stepping --------------------------------------------------------------------------
    def step(self, dt: float) -> None:
        """Advance `dt` s (rounded to whole 2 ms physics steps; at least one)."""
        n = max(1, int(round(dt / self.timestep)))
        for _ in range(n):
            self._physics_step()

    def _physics_step(self) -> None:
        ctrl = self._ctrl
        yaw = float(self._qpos[self._base_yaw])
        c, s = math.cos(yaw), math.sin(yaw)
        vx, vy, wz = self._base_cmd
        ctrl[self._base_act] = (c * vx - s * vy, s * vx + c * vy, wz)
        ctrl[self._lift_act] = self._lift_cmd
        ctrl[self._arm_act] = self._arm_target
        mujoco.mj_step(self.model, self.data)
        self.time += self.timestep
        self._move_people()
        self._scene_changes()
        self._update_grasp()
        self._steps += 1
        if self._steps % CONTACT_LOG_EVERY == 0:
            self._record_contacts()

    def _move_people(self) -> None:
        """Walk each person one physics step along their waypoints, unless the step would take
        them within `PERSON_GIVE_WAY` m of the robot's body: then they wait, as people do.

        People do not dodge, but nobody walks into a robot that stands in their way; so a
        person-robot contact is the robot's doing (it drove into them), which is what the
        benchmarks count.
        """
        for p in self.spec.people:
            clock = self._walk_clock[p.name]
            here = person_position(p, clock)
            ahead = person_position(p, clock + self.timestep)
            if ahead[:2] == here[:2]:
                moves = self.time > clock  # before their start time, or standing at the end
            else:
                gap_now, gap_ahead = self._gap_to_body(*here[:2]), self._gap_to_body(*ahead[:2])
                moves = not (gap_ahead < p.radius + PERSON_GIVE_WAY and gap_ahead < gap_now)
            if moves:
                self._walk_clock[p.name] = clock + self.timestep
            x, y, heading = ahead if moves else here
            mid = self.built.people_mocap[p.name]
            self.data.mocap_pos[mid] = (x, y, 0.0)
            self.data.mocap_quat[mid] = (math.cos(heading / 2), 0.0, 0.0, math.sin(heading / 2))

    def _gap_to_body(self, x: float, y: float) -> float:
        """Distance (m) from point (x, y) to the robot body's footprint rectangle (0 inside)."""
        bx, by, yaw = self.base_pose()
        c, s = math.cos(yaw), math.sin(yaw)
        u, v = c * (x - bx) + s * (y - by), -s * (x - bx) + c * (y - by)
        hx, hy = self.built.robot.body_half_extents[:2]
        return math.hypot(max(abs(u) - hx, 0.0), max(abs(v) - hy, 0.0))

    def person_positions(self) -> dict[str, tuple[float, float]]:
        """Where each person is now, (x, y) m."""
        return {p.name: person_position(p, self._walk_clock[p.name])[:2] for p in self.spec.people}

    def _scene_changes(self) -> None:
        if self.time < self._next_appearance:
            return
        self._next_appearance = min(
            (t for n, t in self.built.hidden_objects.items() if not self._appeared[n] and t > self.time),
            default=math.inf,
        )
        for name, t in self.built.hidden_objects.items():
            if not self._appeared[name] and self.time >= t:
                pos, quat = self.built.object_home[name]
                adr = self.built.object_qpos[name]
                self.data.qpos[adr : adr + 3] = pos
                self.data.qpos[adr + 3 : adr + 7] = quat
                dof = self.model.jnt_dofadr[self.model.body_jntadr[self.built.object_body[name]]]
                self.data.qvel[dof : dof + 6] = 0
                self._appeared[name] = True
                mujoco.mj_forward(self.model, self.data)

    def _jaw_contacts(self) -> dict[str, list[JawContact]]:
        """Per object instance: every contact a jaw makes with it (part, point, normal into it)."""
        d, b = self.data, self.built
        out: dict[str, list[JawContact]] = {}
        if d.ncon == 0:
            return out
        geoms = d.contact.geom[: d.ncon]
        rows = np.nonzero(np.isin(geoms, b.jaw_geoms).any(axis=1))[0]
        for row in rows:
            g1, g2 = int(geoms[row, 0]), int(geoms[row, 1])
            for jaw_index, jaw in enumerate(b.jaw_geoms):
                if jaw not in (g1, g2):
                    continue
                other, sign = (g2, 1.0) if g1 == jaw else (g1, -1.0)
                lab = b.geom_labels[other]
                if lab is None or lab.kind != "object":
                    continue
                con = d.contact[row]
                # MuJoCo's normal points from geom1 to geom2: turn it to point into the object.
                normal = sign * np.asarray(con.frame[:3], dtype=np.float64)
                out.setdefault(lab.instance, []).append(
                    JawContact(
                        jaw_index, lab.part_label, tuple(float(v) for v in con.pos), tuple(float(v) for v in normal)
                    )
                )
        return out

    def _both_jaws_on(self, instance: str) -> bool:
        """Whether each jaw is within `LOSS_DISTANCE` of `instance` now: touching it, or else
        no farther (MuJoCo's geom distance). It runs every physics step while an object is
        held, so it stays in numpy and asks for distances only of a jaw without a contact."""
        d, m = self.data, self.model
        geoms = d.contact.geom[: d.ncon]
        object_geoms = self._object_geoms[instance]
        on_object = np.isin(geoms, object_geoms)
        for jaw in self.built.jaw_geoms:
            if bool((((geoms[:, 0] == jaw) & on_object[:, 1]) | ((geoms[:, 1] == jaw) & on_object[:, 0])).any()):
                continue
            # distances beyond distmax come back as distmax: ask for twice the limit
            near = min(mujoco.mj_geomDistance(m, d, int(jaw), int(g), 2 * LOSS_DISTANCE, None) for g in object_geoms)
            if near > LOSS_DISTANCE:
                return False
        return True

    def _jaw_boxes(self) -> tuple[JawBox, JawBox]:
        d, m = self.data, self.model
        return tuple(  # type: ignore[return-value]
            JawBox(_pose_matrix(d.geom_xpos[g], d.geom_xmat[g]), m.geom_size[g].copy(), sign)
            for g, sign in zip(self.built.jaw_geoms, self._jaw_face_sign)
        )

    def _closing_axis(self) -> NDArray[np.float64]:
        """The TCP's z axis (world): from the fixed jaw towards the moving one."""
        return self.data.xmat[self.built.tcp_body].reshape(3, 3)[:, 2].copy()

    def _face_signs(self) -> tuple[float, float]:
        """Which local z side of each jaw box faces the other jaw (its gripping face)."""
        d = self.data
        g0, g1 = self.built.jaw_geoms
        out = []
        for me, other in ((g0, g1), (g1, g0)):
            z = d.geom_xmat[me].reshape(3, 3)[:, 2]
            out.append(1.0 if float((d.geom_xpos[other] - d.geom_xpos[me]) @ z) >= 0.0 else -1.0)
        return out[0], out[1]

    def pinches(self) -> dict[str, Pinch]:
        """Every object the jaws pinch right now (whatever the gripper is doing)."""
        contacts = self._jaw_contacts()
        if not contacts:
            return {}
        boxes, axis = self._jaw_boxes(), self._closing_axis()
        out = {}
        for instance, cs in contacts.items():
            pinch = find_pinch(instance, cs, boxes, axis)
            if pinch is not None:
                out[instance] = pinch
        return out

    def _update_grasp(self) -> None:
        q_grip = float(self._qpos[self._grip_q])
        target = float(self._arm_target[6])
        if self.grasp is not None:
            self._keep_or_lose_pinch(q_grip, target)
            return
        if self._slipping is not None:
            if target < self._grasp_q - RELEASE_MARGIN:
                self._end_slip()
            return
        squeezing = target - q_grip >= CLOSING_MARGIN and abs(float(self._qvel[self._grip_v])) <= STALL_SPEED
        pinches = self.pinches() if squeezing else {}
        # A pinch must hold, squeezed, for SQUEEZE_STEPS in a row: a brush in passing is no grasp.
        self._squeeze = {i: self._squeeze.get(i, 0) + 1 for i in pinches}
        for instance, count in self._squeeze.items():
            if count < SQUEEZE_STEPS:
                continue
            self._grasp_q = q_grip
            self._squeeze = {}
            if self.slip_grasps:
                self._start_slip(instance)
                return
            self._weld(instance)
            self.grasp = self._grasp_record(pinches[instance])
            return

    def _grasp_record(self, pinch: Pinch) -> Grasp:
        touched = {c.part for cs in self._jaw_contacts().values() for c in cs}
        return Grasp(
            pinch.instance,
            self.built.objects[pinch.instance].label,
            pinch.parts,
            self.time,
            touched_parts=tuple(sorted(touched)),
            fixed_contact=pinch.fixed,
            moving_contact=pinch.moving,
            pinch_angle_deg=pinch.angle_deg,
        )

    def _keep_or_lose_pinch(self, q_grip: float, target: float) -> None:
        """Release the weld when the gripper opens (commanded or forced) or a jaw lets go."""
        assert self.grasp is not None
        if target < self._grasp_q - RELEASE_MARGIN or q_grip < self._grasp_q - RELEASE_MARGIN:
            self._unweld()
            return
        self._jaw_off = 0 if self._both_jaws_on(self.grasp.instance) else self._jaw_off + 1
        if self._jaw_off >= LOSS_STEPS:
            self._unweld()

    def _start_slip(self, instance: str) -> None:
        # The object passes through the jaws until the gripper opens again, so it drops.
        m = self.model
        geoms = self._object_geoms[instance]
        self._slip_saved = (m.geom_contype[geoms].copy(), m.geom_conaffinity[geoms].copy())
        m.geom_contype[geoms] = 0
        m.geom_conaffinity[geoms] = self._slip_saved[1] & ~ARM
        self._slipping = instance

    def _end_slip(self) -> None:
        assert self._slipping is not None and self._slip_saved is not None
        geoms = self._object_geoms[self._slipping]
        self.model.geom_contype[geoms], self.model.geom_conaffinity[geoms] = self._slip_saved
        self._slipping = None
        self._slip_saved = None

    def release_grasp(self) -> Grasp | None:
        """Let go of the held object now (a fault: the object slips out). Returns what was held."""
        held = self.grasp
        if held is not None:
            self._unweld()
            self._start_slip(held.instance)
        return held

    def _weld(self, instance: str) -> None:
        b, m, d = self.built, self.model, self.data
        T_g = _pose_matrix(d.xpos[b.gripper_body], d.xmat[b.gripper_body])
        body = b.object_body[instance]
        T_o = _pose_matrix(d.xpos[body], d.xmat[body])
        rel = np.linalg.inv(T_g) @ T_o
        x, y, z, w = Rotation.from_matrix(rel[:3, :3]).as_quat()
        eq = b.object_weld[instance]
        m.eq_data[eq, 0:3] = 0.0
        m.eq_data[eq, 3:6] = rel[:3, 3]
        m.eq_data[eq, 6:10] = (w, x, y, z)
        d.eq_active[eq] = 1
        # The welded object is between the jaws: they close no further than where they met it.
        m.jnt_range[self._gripper_joint, 1] = min(float(d.qpos[b.arm_qpos[6]]), self._arm_range[6, 1])

    def _unweld(self) -> None:
        assert self.grasp is not None
        self.data.eq_active[self.built.object_weld[self.grasp.instance]] = 0
        self.model.jnt_range[self._gripper_joint] = self._arm_range[6]
        self.grasp = None
        self._jaw_off = 0

    def _record_contacts(self) -> None:
        d = self.data
        now: set[tuple[str, str]] = set()
        if d.ncon:
            geoms = d.contact.geom[: d.ncon]
            # Most contacts are objects resting on furniture: filter in numpy, loop over the few left.
            rows = np.nonzero(self._is_robot_geom[geoms].any(axis=1))[0]
            for g1, g2 in geoms[rows]:
                for mine, other in ((g1, g2), (g2, g1)):
                    if self._is_base_geom[mine]:
                        part = "base"
                    elif self._is_arm_geom[mine]:
                        part = "arm"
                    else:
                        continue
                    inst = self._geom_object[other]
                    if inst and not (part == "arm" and self.grasp is not None and inst == self.grasp.instance):
                        now.add((part, inst))
        if now != self._touching:
            for part, inst in sorted(now - self._touching):
                self.contacts.append(Contact(self.time, part, inst, self._instance_label[inst]))
            self._touching = now

    # -- state -----------------------------------------------------------------------------
    def base_pose(self) -> tuple[float, float, float]:
        x, y, yaw = self._qpos[self._base_q].tolist()
        return x, y, math.atan2(math.sin(yaw), math.cos(yaw))

    def body_height(self) -> float:
        """The body's height, m from standing height (what the lift servo achieved)."""
        return float(self._qpos[self._lift_q])

    def base_velocity(self) -> tuple[float, float, float]:
        """Body-frame (vx, vy, wz) achieved, m/s, m/s, rad/s."""
        vxw, vyw, wz = self._qvel[self._base_v].tolist()
        yaw = float(self._qpos[self._base_yaw])
        c, s = math.cos(yaw), math.sin(yaw)
        return c * vxw + s * vyw, -s * vxw + c * vyw, wz

    def arm_q(self) -> NDArray[np.float64]:
        return self._qpos[self._arm_q].copy()

    def arm_dq(self) -> NDArray[np.float64]:
        return self._qvel[self._arm_v].copy()

    def arm_tau(self) -> NDArray[np.float64]:
        """Motor torques, N m (joints 1..6 then the gripper): servo force + gravity compensation."""
        return self._actuator_force[self._arm_act] + self._qfrc_gravcomp[self._arm_v]

    def static_scene(self) -> StaticScene:
        """The world's fixed geometry as a model of its own (built on first use, then kept)."""
        if self._static_scene is None:
            self._static_scene = build_static_scene(self.built)
        return self._static_scene

    def body_pose(self, body: int) -> NDArray[np.float64]:
        """T_world_body, 4x4."""
        return _pose_matrix(self.data.xpos[body], self.data.xmat[body])

    def object_pose(self, name: str) -> NDArray[np.float64]:
        """T_world_object (origin at the object's bottom centre as placed)."""
        if name not in self.built.object_body:
            raise KeyError(f"no object named '{name}' (have: {', '.join(sorted(self.built.object_body))})")
        return self.body_pose(self.built.object_body[name])

    def object_present(self, name: str) -> bool:
        """False for a scene-change object before its appear time."""
        return self._appeared.get(name, True)

    def state_digest(self) -> bytes:
        """Bytes of the full physics state (for determinism checks)."""
        return np.concatenate([[self.time], self.data.qpos, self.data.qvel, self.data.act]).tobytes()
