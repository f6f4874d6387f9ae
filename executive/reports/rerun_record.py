"""A rerun recording of a run: `geff run|task --rerun FILE.rrd` (and `--rerun-serve`, live).

Entities (the `world` entity is the `map` frame, ROS REP 103/105: x forward, y left, z up,
metres; cameras' optical frames x right, y down, z forward), on the `run` timeline (the run's
clock, simulated seconds in simulation):

    world/map/points        the point map coloured by the current step's query score (inferno)
    world/map/grid          the semantic grid's cells at z=0: grey = cost, cyan impassable,
                            magenta the mission's avoided regions
    world/robot             T_map_base (base_link); world/robot/arm the Z1's links (stick figure),
                            world/robot/arm/tcp the gripper's TCP pose
    world/cameras/head|wrist   Pinhole + RGB (JPEG) + depth (m), posed T_map_cam
    world/paths/driven|planned the base path driven so far, the last planned path
    world/goal, world/clusters/receptacle|object|part, world/grasp
    tree/<node>             each node's status changes as a state timeline (StateChange, the
                            tree picture's colours) and as text; tree/<node>/status as a
                            number: 0 not run, 1 running, 2 success, 3 failure
    log                     every run-log event as text

The recorder only reads: camera frames through `watch.CameraTap` (no extra captures), the map
through the perception service underneath the run log's wrapper (so the log is unchanged), with
texts the run has already used (`watch.RunTexts`: a text embedded first by a viewer would change
the run's numbers in their last bits), at
most every `map_period_s` of run time, at most `max_points` points each time (an even stride).
"""

from __future__ import annotations

import logging
import re
from pathlib import Path
from typing import Any

import numpy as np

from executive.reports.run_map import COLOURS, gather_layers, grid_layers
from executive.run.watch import RunTexts, RunWatcher, camera_taps

log = logging.getLogger("geff.rerun")
STATUS_VALUE = {"INVALID": 0.0, "RUNNING": 1.0, "SUCCESS": 2.0, "FAILURE": 3.0}
STATUS_LEVEL = {"INVALID": "DEBUG", "RUNNING": "INFO", "SUCCESS": "INFO", "FAILURE": "ERROR"}


def _rgb(colour: str) -> list[int]:
    return [int(colour[i : i + 2], 16) for i in (1, 3, 5)]


def entity_name(text: str) -> str:
    """A rerun entity path part for a node name (its own characters kept readable)."""
    return re.sub(r"[^A-Za-z0-9_\-.]+", "_", text).strip("_") or "node"


def query_text(mission: Any, index: int | None) -> str | None:
    """What the step at `index` looks for (its query), else the mission's main query."""
    from executive.missions.model import step_name
    from executive.reports.run_map import main_query

    if index is None or index >= len(mission.steps):
        return main_query(mission)
    step = mission.steps[index]
    params = getattr(step, step_name(step))
    for key in ("object", "part", "target"):
        if getattr(params, key, None):
            return str(getattr(params, key))
    until = getattr(params, "until", None)
    if until:
        return str(until[0])
    for earlier in reversed(mission.steps[:index]):  # wrist_multiview, grasp: the object before
        text = getattr(getattr(earlier, step_name(earlier)), "object", None)
        if text:
            return str(text)
    return main_query(mission)


class RerunRecorder(RunWatcher):
    """Records a run with rerun-sdk to `path` (.rrd) and/or serves it live over gRPC."""

    def __init__(
        self,
        path: Path | None = None,
        serve: bool = False,
        map_period_s: float = 2.0,
        frame_period_s: float = 0.25,
        max_points: int = 30_000,
        application_id: str = "geff",
    ) -> None:
        import rerun as rr

        self.rr = rr
        self.path = path
        self.serve = serve
        self.map_period_s = map_period_s
        self.frame_period_s = frame_period_s
        self.max_points = max_points  # per point-map log: a 37 s demo run stays near 10 MB
        self.rec = rr.RecordingStream(application_id)
        self.url: str | None = None
        self._last_map = -np.inf
        self._last_frame: dict[str, float] = {}
        self._plan_id: int | None = None
        self._driven: list[list[float]] = []
        self._arm: Any = None
        self._mission: Any = None
        self._session: Any = None
        self._texts = RunTexts()
        self._configured: set[str] = set()
        self._ended = False

    # -- RunWatcher ---------------------------------------------------------------------------
    def start(self, mission: Any, tree: Any, session: Any, run_log: Any) -> None:
        rr = self.rr
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.rec.save(str(self.path))
        if self.serve:
            self.url = self.rec.serve_grpc()
            log.warning("rerun: live at %s (open with: rerun --connect %s)", self.url, self.url)
        self._mission, self._session = mission, session
        self.rec.send_recording_name(f"{mission.name} in {mission.world}")
        self.rec.send_blueprint(blueprint())
        self.rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)  # REP 103: map frame
        self.rec.log("tree", rr.TextDocument(_tree_text(tree), media_type="text/markdown"), static=True)
        for tap in camera_taps(session.ctx).values():
            tap.listeners.append(self._frame)
        listeners = getattr(run_log, "listeners", None)
        if listeners is not None:
            listeners.append(self._texts)
            listeners.append(self._event)

    def after_tick(self, now: float, tree: Any, session: Any) -> None:
        self.rec.set_time("run", duration=now)
        self._pose(session)
        if now - self._last_map >= self.map_period_s:
            self._last_map = now
            step = tree.current_step()
            self._map(session, query_text(self._mission, step.index if step is not None else None))
        self._plans()

    def finish(self, result: Any) -> None:
        try:
            self._ended = True  # the run is over: any text may be embedded now
            self.rec.set_time("run", duration=float(result.elapsed))
            self._map(self._session, query_text(self._mission, None))
            self._plans(force=True)
            self.rec.log(
                "log",
                self.rr.TextLog(
                    f"run ended: {result.outcome}" + (f" ({result.reason})" if result.reason else ""),
                    level="INFO" if result.success else "ERROR",
                ),
            )
        finally:
            self.rec.flush()
            if not self.serve:
                self.rec.disconnect()

    # -- streams ------------------------------------------------------------------------------
    def _event(self, record: dict[str, Any]) -> None:
        rr = self.rr
        t = float(record.get("t", 0.0) or 0.0)
        self.rec.set_time("run", duration=t)
        event = record.get("event", "")
        fields = {k: v for k, v in record.items() if k not in ("seq", "t", "event")}
        if event == "status":
            node, to = str(fields.get("node")), str(fields.get("to"))
            path = f"tree/{entity_name(node)}"
            why = f": {fields['reason']}" if fields.get("reason") else ""
            if path not in self._configured:  # the state timeline's colours: the tree picture's
                self._configured.add(path)
                self.rec.log(path, _state_configuration(rr), static=True)
            self.rec.log(
                path,
                rr.TextLog(
                    f"{node}: {fields.get('from', '').lower()} -> {to.lower()}{why}", level=STATUS_LEVEL.get(to, "INFO")
                ),
                rr.StateChange(state=to.lower()),
            )
            self.rec.log(f"{path}/status", rr.Scalars([STATUS_VALUE.get(to, -1.0)]))
        level = "ERROR" if event in ("exception", "driver_fault", "guard_failure", "skill_failure") else "INFO"
        text = " ".join(f"{k}={v}" for k, v in fields.items())
        self.rec.log("log", rr.TextLog(f"{event} {text}"[:2000], level=level))

    def _frame(self, camera: str, frame: Any) -> None:
        rr = self.rr
        stamp = float(getattr(frame, "stamp", 0.0))
        if stamp - self._last_frame.get(camera, -np.inf) < self.frame_period_s:
            return
        self._last_frame[camera] = stamp
        self.rec.set_time("run", duration=stamp)
        path = f"world/cameras/{camera}"
        T = np.asarray(frame.T_world_cam, float)
        self.rec.log(path, rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]))
        k = frame.intrinsics
        h, w = frame.rgb.shape[:2]
        self.rec.log(
            path,
            rr.Pinhole(
                image_from_camera=k.matrix(),
                resolution=[w, h],
                camera_xyz=rr.ViewCoordinates.RDF,
                image_plane_distance=0.3,
            ),
        )
        self.rec.log(f"{path}/rgb", rr.Image(np.ascontiguousarray(frame.rgb[..., :3])).compress(jpeg_quality=80))
        # millimetres as uint16: half the bytes of float32 metres, finer than the sensor's noise
        depth_mm = np.clip(np.nan_to_num(np.asarray(frame.depth, float)) * 1000.0, 0, 65535).astype(np.uint16)
        self.rec.log(f"{path}/depth", rr.DepthImage(depth_mm, meter=1000.0))

    def _pose(self, session: Any) -> None:
        rr = self.rr
        try:
            T = np.asarray(session.ctx.T_map_base(), float)
        except Exception:  # no pose yet
            return
        self.rec.log("world/robot", rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]))
        self._driven.append([float(T[0, 3]), float(T[1, 3]), 0.02])
        if len(self._driven) % 10 == 1:
            self.rec.log("world/paths/driven", rr.LineStrips3D([self._driven], colors=[_rgb(COLOURS["driven"])]))
        self._arm_pose(session)

    def _arm_pose(self, session: Any) -> None:
        rr = self.rr
        try:
            q = np.asarray(session.ctx.arm.q(), float)[:6]
            if self._arm is None:
                from motion.z1_kinematics import Z1Kinematics

                self._arm = Z1Kinematics(T_base_arm=np.asarray(session.ctx.T_base_arm, float))
            links = self._arm.all_link_poses(q)
        except Exception:  # a fake arm, or no joint state yet: no arm drawn
            return
        T_base_arm = self._arm.T_base_arm
        points = [(T_base_arm @ T)[:3, 3] for T in links.values()]
        self.rec.log("world/robot/arm", rr.LineStrips3D([points], colors=[[90, 90, 90]], radii=0.02))
        T_tcp = self._arm.fk_base(q)
        self._frame_axes("world/robot/arm/tcp", T_tcp, 0.1)

    def _map(self, session: Any, text: str | None) -> None:
        rr = self.rr
        perception = getattr(session.ctx.perception, "inner", session.ctx.perception)
        allow = None if self._ended else self._texts.allow
        if text is not None and (allow is None or allow([text])):
            try:
                q = perception.query([text])
                points, scores = np.asarray(q.points, float), np.asarray(q.scores, float)
            except Exception:
                points = np.zeros((0, 3))
            if len(points) > self.max_points:  # an even stride: the map's shape, bounded size
                keep = np.linspace(0, len(points) - 1, self.max_points).astype(int)
                points, scores = points[keep], scores[keep]
            if len(points):
                import matplotlib

                colours = (matplotlib.colormaps["inferno"](np.clip(scores, 0, 1))[:, :3] * 255).astype(np.uint8)
                self.rec.log("world/map/points", rr.Points3D(points, colors=colours, radii=0.012))
                self.rec.log("world/map/query", rr.TextLog(f"score of '{text}'"))
        from executive.reports.run_map import avoid_texts

        cost = getattr(getattr(session.ctx, "config", None), "avoid_cost", 100.0)
        grid, impassable, avoided = grid_layers(perception, avoid_texts(self._mission), cost, allow)
        if grid is not None:
            self.rec.log("world/map/grid", _grid_points(rr, grid, impassable, avoided))

    def _plans(self, force: bool = False) -> None:
        rr = self.rr
        layers = (
            gather_layers(self._mission, None, self._session, with_grid=False, with_query=False)
            if self._session
            else None
        )
        if layers is None:
            return
        if layers.planned is not None and (force or id(layers.planned) != self._plan_id):
            self._plan_id = id(layers.planned)
            strip = np.column_stack([layers.planned, np.full(len(layers.planned), 0.03)])
            self.rec.log("world/paths/planned", rr.LineStrips3D([strip], colors=[_rgb(COLOURS["planned"])]))
        if layers.goal is not None:
            T = layers.goal
            self._frame_axes("world/goal", T, 0.3)
        for kind, cluster in layers.clusters.items():
            lo, hi = np.asarray(cluster.lower, float), np.asarray(cluster.upper, float)
            self.rec.log(
                f"world/clusters/{kind}",
                rr.Boxes3D(
                    centers=[(lo + hi) / 2],
                    half_sizes=[(hi - lo) / 2],
                    labels=[f"{kind}: {cluster.label}"],
                    colors=[_rgb(COLOURS[kind])],
                ),
            )
        if layers.grasp is not None:
            T = layers.grasp
            self._frame_axes("world/grasp", T, 0.1)

    def _frame_axes(self, entity: str, T: np.ndarray, length: float) -> None:
        """A pose as a transform with its axes drawn (x red, y green, z blue), m."""
        rr = self.rr
        self.rec.log(entity, rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]), rr.TransformAxes3D(length))


def _state_configuration(rr: Any) -> Any:
    from executive.reports.tree_picture import STATUS_FILL

    names = {"SUCCESS": "success", "FAILURE": "failure", "RUNNING": "running", "INVALID": "invalid"}
    values = [names[s.name] for s in STATUS_FILL]
    colours = [_rgb(fill) for fill, _ in STATUS_FILL.values()]
    return rr.StateConfiguration(values=values, colors=colours)


def blueprint() -> Any:
    """The viewer's layout: the 3D map frame, the head camera, node statuses on a state
    timeline, the run log."""
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(origin="world", name="map frame (REP 103)"),
                rrb.StateTimelineView(origin="tree", name="tree node statuses"),
                row_shares=[3, 2],
            ),
            rrb.Vertical(
                rrb.Spatial2DView(origin="world/cameras/head", name="head camera"),
                rrb.Spatial2DView(origin="world/cameras/wrist", name="wrist camera"),
                rrb.TextLogView(origin="log", name="run log"),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


def _grid_points(rr: Any, grid: Any, impassable: np.ndarray, avoided: np.ndarray) -> Any:
    """The known cells as points at z=0, coloured by cost (grey), impassable and avoided."""
    known = np.asarray(grid.known, bool)
    i, j = np.nonzero(known)
    x = grid.origin_x + (j + 0.5) * grid.resolution
    y = grid.origin_y + (i + 0.5) * grid.resolution
    cost = np.asarray(grid.cost, float)[i, j]
    finite = np.isfinite(cost)
    top = max(float(cost[finite].max()) if finite.any() else 1.0, 1.0)
    grey = (230 - 150 * np.clip(np.where(finite, cost, 0.0) / top, 0, 1)).astype(np.uint8)
    colours = np.stack([grey, grey, grey], axis=1)
    colours[avoided[i, j]] = _rgb(COLOURS["avoided"])
    colours[impassable[i, j]] = _rgb(COLOURS["impassable"])
    return rr.Points3D(np.column_stack([x, y, np.zeros_like(x)]), colors=colours, radii=grid.resolution / 2)


def _tree_text(tree: Any) -> str:
    import py_trees

    return "```\n" + py_trees.display.unicode_tree(tree.root) + "\n```"


def replay_path(run_dir: Path) -> Path:
    """The recording of a run directory (DIR/run.rrd), or FileNotFoundError saying how to make one."""
    path = run_dir / "run.rrd" if run_dir.is_dir() else run_dir
    if not path.exists():
        raise FileNotFoundError(
            f"{path} does not exist: record a run with `geff run M.yaml --rerun "
            f"{run_dir}/run.rrd` (or `--report {run_dir} --rerun`)"
        )
    return path
