"""The runner: tick a mission's tree on the session's clock until it ends, then stop safely.

    result = run_mission(mission, RunConfig(report_dir=Path("runs/demo")))

Lifecycle of one run:
1. open a session (simulation unless `robot_config`), build the tree, write `run_start`;
2. tick at `mission.rate_hz` on the session's clock: tick the tree, log every node's status
   change, new plans and driver faults, then `session.advance(period)`;
3. end on SUCCESS/FAILURE of the root, on Ctrl-C (SIGINT: the tree is stopped, which terminates
   the running skill and its motion), on `max_time`, or on any exception;
4. always: stop the tree, `session.safe_stop` (base zero, arm hold), log `safe_stop` and
   `run_end`, write the report (report.json, tree dot+SVG, map picture), close the session.
   Step 4 cannot be interrupted: a Ctrl-C during it is noted (`interrupt_ignored`) and ignored
   until the robot is stopped and the report written.

The log becomes `run.jsonl` only once the session has started (see `executive.run.runlog`): a run
that fails to start leaves the folder's earlier run as it was.
"""

from __future__ import annotations

import math
import os
import signal
import threading
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import py_trees
from py_trees.common import Status

from executive.missions.model import Mission
from executive.run.runlog import RunLog
from executive.run.tree import MakeStep, MissionTree, build_tree, failure_reason
from executive.run.watch import guarded
from executive.sessions.session import RunError, Session
from perception.types import PerceptionError


@dataclass
class RunConfig:
    """How to run: where to write the report, which robot, limits, terminal output."""

    report_dir: Path | None = None
    robot_config: Path | None = None
    max_time: float | None = None  # s of run time
    progress: bool = True
    write_pictures: bool = True
    #: Simulation only: camera image size (width, height); the harness's default when None.
    image_size: tuple[int, int] | None = None
    #: Simulation only: network faults on the driver links (`executive.run.faults.FaultSpec`).
    faults: Any | None = None
    #: Watchers of the run (executive.run.watch.RunWatcher: recorder, live page); never change it.
    watchers: list[Any] = field(default_factory=list)


@dataclass
class PhaseResult:
    """One mission step's outcome."""

    index: int
    step: str
    status: str = "not_run"  # not_run | running | success | failure | preempted
    attempts: int = 0
    started_at: float | None = None
    ended_at: float | None = None
    reason: str | None = None

    @property
    def duration(self) -> float | None:
        if self.started_at is None or self.ended_at is None:
            return None
        return self.ended_at - self.started_at


@dataclass
class RunResult:
    """What happened. `elapsed` is run-clock time (simulated in simulation); `wall_s` host time."""

    success: bool
    reason: str | None
    elapsed: float
    wall_s: float
    ticks: int
    phases: list[PhaseResult]
    outcome: str  # success | failure | preempted | timeout | exception
    report_dir: Path | None = None
    log_path: Path | None = None
    ground_truth: dict[str, Any] | None = None
    safe_stop: dict[str, Any] = field(default_factory=dict)
    events: list[dict[str, Any]] = field(default_factory=list)
    #: Base pose (x, y, yaw) in `map` after every tick.
    trajectory: list[tuple[float, float, float]] = field(default_factory=list)


class _Interrupt:
    """SIGINT -> a flag the tick loop reads between ticks (never an exception mid-tick).

    A second Ctrl-C while ticking raises KeyboardInterrupt (a tick that hangs can be left);
    once `shield()` is called (the safe stop has begun) every Ctrl-C is only counted."""

    def __init__(self) -> None:
        self.requested = threading.Event()
        self.ignored = 0
        self._shielded = False
        self._previous: Any = None
        self._installed = False

    def shield(self) -> None:
        self._shielded = True

    def __enter__(self) -> "_Interrupt":
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handle)
            self._installed = True
        return self

    def _handle(self, signum: int, frame: Any) -> None:
        if self._shielded:
            self.ignored += 1
            # os.write, not print: a signal handler may run in the middle of another print.
            os.write(2, b"geff: stopping the robot safely and writing the report; Ctrl-C is ignored until done\n")
            return
        if self.requested.is_set():  # a second Ctrl-C: the user means it
            raise KeyboardInterrupt
        self.requested.set()

    def __exit__(self, *exc: Any) -> None:
        if self._installed:
            signal.signal(signal.SIGINT, self._previous)


class _Observer:
    """Turns what changed since the last tick into run-log events."""

    def __init__(self, tree: MissionTree, session: Session, log: RunLog) -> None:
        self.tree = tree
        self.session = session
        self.log = log
        self.statuses: dict[int, Status] = {}
        self.phases = [PhaseResult(s.index, s.name) for s in tree.steps]
        self.faults: dict[str, str | None] = {"base": None, "arm": None}
        self.plan_ids: dict[str, int] = {}
        self.trajectory: list[tuple[float, float, float]] = []
        self._bb = py_trees.blackboard.Client(name="executive.run.runner")
        self._plan_keys = self._register_plan_keys()

    def _register_plan_keys(self) -> list[str]:
        try:
            from skills import keys
        except ImportError:
            return []
        plan_keys = [keys.BASE_PATH, keys.BASE_GOAL, keys.GRASP_PLAN]
        for key in plan_keys:
            self._bb.register_key(key, access=py_trees.common.Access.READ)
        return plan_keys

    def after_tick(self, now: float) -> None:
        for node in self.tree.root.iterate():
            previous = self.statuses.get(id(node), Status.INVALID)
            if node.status != previous:
                self.statuses[id(node)] = node.status
                fields: dict[str, Any] = {"node": node.name, "from": previous.name, "to": node.status.name}
                if node.status == Status.FAILURE:
                    fields["reason"] = failure_reason(node)
                self.log.write("status", t=now, **fields)
        for step, phase in zip(self.tree.steps, self.phases):
            status = step.node.status
            if status == Status.RUNNING and phase.started_at is None:
                phase.started_at, phase.status = now, "running"
            if status in (Status.SUCCESS, Status.FAILURE) and phase.status == "not_run":
                phase.started_at = now  # started and finished within one tick
                phase.status = "running"
            if status in (Status.SUCCESS, Status.FAILURE) and phase.status == "running":
                phase.ended_at = now
                phase.status = "success" if status == Status.SUCCESS else "failure"
                phase.reason = getattr(step.node, "failure_reason", None) if status == Status.FAILURE else None
            phase.attempts = max(phase.attempts, getattr(step.node, "attempt", 0))
        self._plans(now)
        self._faults(now)
        self._pose()

    def _pose(self) -> None:
        try:
            T = self.session.ctx.T_map_base()
        except Exception:  # no pose (a driver without state yet): nothing to draw
            return
        if not self.trajectory and np.array_equal(T, np.eye(4)):
            return  # the first ticks can come before the driver's first state frame
        self.trajectory.append((float(T[0, 3]), float(T[1, 3]), math.atan2(float(T[1, 0]), float(T[0, 0]))))

    def _plans(self, now: float) -> None:
        for key in self._plan_keys:
            if not self._bb.exists(key):
                continue
            value = self._bb.get(key)
            if self.plan_ids.get(key) == id(value):
                continue
            self.plan_ids[key] = id(value)
            self.log.write("plan", t=now, key=key, summary=_summarise(value))

    def _faults(self, now: float) -> None:
        ctx = self.session.ctx
        for device, handle in (("base", ctx.base), ("arm", ctx.arm)):
            try:
                fault = handle.fault()
            except Exception as error:  # a driver that cannot even report is itself a fault
                fault = f"{type(error).__name__}: {error}"
            if fault != self.faults[device]:
                self.faults[device] = fault
                self.log.write("driver_fault", t=now, device=device, fault=fault)

    def preempted(self, now: float) -> None:
        for phase in self.phases:
            if phase.status == "running":
                phase.status, phase.ended_at, phase.reason = "preempted", now, "pre-empted"


def _summarise(value: Any) -> Any:
    """A short, deterministic description of a plan value for the log."""
    import numpy as np

    if isinstance(value, np.ndarray):
        if value.shape == (4, 4):
            return {"xyz": value[:3, 3].tolist()}
        if value.ndim == 2 and len(value):
            steps = np.linalg.norm(np.diff(value[:, :2], axis=0), axis=1) if len(value) > 1 else np.zeros(0)
            return {
                "points": int(len(value)),
                "length_m": float(steps.sum()),
                "start": value[0].tolist(),
                "end": value[-1].tolist(),
            }
    if hasattr(value, "__dataclass_fields__"):
        return type(value).__name__
    return repr(value)[:200]


def open_session(mission: Mission, config: RunConfig, log: Callable[..., Any]) -> Session:
    """Simulation by default; hardware when `config.robot_config` names a robot file."""
    if config.robot_config is not None:
        from executive.sessions.hardware import HardwareSession

        if config.faults:
            raise RunError("faults are injected in simulation only, not on the real robot")
        return HardwareSession.open(mission, config.robot_config, log)
    from executive.sessions.sim import SimSession

    return SimSession.open(mission, log, image_size=config.image_size, faults=config.faults)


def _reason_of(tree: MissionTree) -> str | None:
    for step in tree.steps:
        if step.node.status == Status.FAILURE:
            return f"{step.label}: {getattr(step.node, 'failure_reason', None) or failure_reason(step.node)}"
    if tree.guard is not None and tree.guard.status == Status.FAILURE:
        return f"guard: {tree.guard.feedback_message or 'failed'}"
    return failure_reason(tree.root)


def run_mission(
    mission: Mission,
    config: RunConfig | None = None,
    session: Session | None = None,
    make_step: MakeStep | None = None,
    guard: Callable[[Any], py_trees.behaviour.Behaviour] | None = None,
    on_tick: Callable[[int, Session], None] | None = None,
) -> RunResult:
    """Run `mission` to its end and write the report; see the module docstring.

    `session`, `make_step` and `guard` replace the defaults (tests); `on_tick(tick, session)` is
    called after every tick (tests use it to inject faults or Ctrl-C)."""
    config = config or RunConfig()
    if config.max_time is not None and not (math.isfinite(config.max_time) and config.max_time > 0):
        raise RunError(f"max_time must be a finite number of seconds > 0, got {config.max_time}")
    report_dir = config.report_dir
    if report_dir is not None:
        report_dir.mkdir(parents=True, exist_ok=True)
    log_path = report_dir / "run.jsonl" if report_dir is not None else None
    clock_box: list[Any] = []
    log = RunLog(log_path, now=lambda: clock_box[0].now() if clock_box else 0.0)
    wall_start = time.monotonic()
    try:
        if session is None:
            try:
                session = open_session(mission, config, log)
            except RunError:
                raise
            except (ValueError, OSError, ImportError, PerceptionError) as error:
                raise RunError(f"cannot start: {error}") from error
        clock_box.append(session.ctx.clock)
        session.ctx.log = log
        _log_perception(session, log)
        py_trees.blackboard.Blackboard.clear()
        try:
            tree = build_tree(mission, session.ctx, make_step=make_step, guard=guard)
            tree.root.setup_with_descendants()
        except Exception as error:  # a step the skills cannot build: nothing has moved yet
            raise RunError(f"cannot build the mission's tree: {type(error).__name__}: {error}") from error
    except BaseException:
        log.discard()  # nothing ran: an earlier run's log in this folder stays as it was
        if session is not None:
            session.close()
        raise
    log.commit()
    return _tick_loop(mission, config, session, tree, log, wall_start, on_tick)


def _with_belief(truth: dict[str, Any] | None, outcome: str, success: bool) -> dict[str, Any] | None:
    """Ground truth with what the robot believed beside it: its outcome, and whether that
    agrees with the judge's `task_success` (on hardware there is no judge: left as it is)."""
    if truth is None or "task_success" not in truth:
        return truth
    return {
        **truth,
        "robot_outcome": outcome,
        "robot_success": success,
        "belief_agrees": success == bool(truth["task_success"]),
    }


def _log_perception(session: Session, log: RunLog) -> None:
    from executive.run.perception_log import LoggedPerception

    if not isinstance(session.ctx.perception, LoggedPerception):
        session.ctx.perception = LoggedPerception(session.ctx.perception, log)


def _tick_loop(
    mission: Mission,
    config: RunConfig,
    session: Session,
    tree: MissionTree,
    log: RunLog,
    wall_start: float,
    on_tick: Callable[[int, Session], None] | None,
) -> RunResult:
    from executive.cli.progress import Progress

    clock = session.ctx.clock
    period = 1.0 / mission.rate_hz
    observer = _Observer(tree, session, log)
    start = clock.now()
    log.write(
        "run_start",
        mission=mission.name,
        world=mission.world,
        seed=mission.seed,
        session=session.description,
        steps=mission.step_names(),
        rate_hz=mission.rate_hz,
    )
    outcome, reason, ticks = "failure", None, 0
    progress = Progress(mission, tree, enabled=config.progress)
    watchers = _watchers(config)
    for watcher in watchers:
        guarded(watcher, "start", mission, tree, session, log)
    with _Interrupt() as interrupt:
        with progress:
            try:
                while True:
                    tree.root.tick_once()
                    ticks += 1
                    now = clock.now()
                    observer.after_tick(now)
                    for watcher in watchers:
                        guarded(watcher, "after_tick", now, tree, session)
                    progress.update(now - start, session, log)
                    if on_tick is not None:
                        on_tick(ticks, session)
                    if tree.root.status == Status.SUCCESS:
                        outcome = "success"
                        break
                    if tree.root.status == Status.FAILURE:
                        outcome, reason = "failure", _reason_of(tree)
                        break
                    if interrupt.requested.is_set():
                        outcome, reason = "preempted", "interrupted (Ctrl-C)"
                        break
                    if config.max_time is not None and now - start >= config.max_time:
                        outcome, reason = "timeout", f"run time limit of {config.max_time:g} s reached"
                        break
                    # A step never runs past the time limit: the last one is cut to what is left, and
                    # the run ends there (the simulation may keep a remainder below one control
                    # cycle, so waiting for the clock to reach the limit exactly could never end).
                    # The 1 µs margin keeps round-off from cutting an ordinary last step.
                    left = math.inf if config.max_time is None else start + config.max_time - now
                    if left + 1e-6 < period:
                        session.advance(max(left, 0.0))
                        outcome, reason = "timeout", f"run time limit of {config.max_time:g} s reached"
                        break
                    session.advance(period)
            except KeyboardInterrupt:
                outcome, reason = "preempted", "interrupted (Ctrl-C)"
            except Exception as error:
                outcome, reason = "exception", f"{type(error).__name__}: {error}"
                log.write("exception", error=reason, traceback=traceback.format_exc(limit=8))
            finally:
                interrupt.shield()  # from here to the report, Ctrl-C is noted, not obeyed
                stop_facts = _stop(tree, session, observer, log, outcome, reason)
        return _finish(
            mission,
            config,
            session,
            tree,
            log,
            observer,
            interrupt,
            watchers,
            (outcome, reason, ticks, start, wall_start, stop_facts),
        )


def _finish(
    mission: Mission,
    config: RunConfig,
    session: Session,
    tree: MissionTree,
    log: RunLog,
    observer: "_Observer",
    interrupt: _Interrupt,
    watchers: list[Any],
    run: tuple[Any, ...],
) -> RunResult:
    """Log the end, write the report and close the session (still shielded from Ctrl-C)."""
    outcome, reason, ticks, start, wall_start, stop_facts = run
    now = session.ctx.clock.now()
    result = RunResult(
        success=outcome == "success",
        reason=reason,
        elapsed=now - start,
        wall_s=time.monotonic() - wall_start,
        ticks=ticks,
        phases=observer.phases,
        outcome=outcome,
        report_dir=config.report_dir,
        log_path=log.path,
        safe_stop=stop_facts,
        trajectory=observer.trajectory,
    )
    try:
        result.ground_truth = _with_belief(session.ground_truth(), outcome, result.success)
        if interrupt.ignored:
            log.write("interrupt_ignored", count=interrupt.ignored, reason="Ctrl-C during the safe stop")
        log.write("run_end", outcome=outcome, success=result.success, reason=reason, ticks=ticks)
        result.events = list(log.events)
        for watcher in watchers:
            guarded(watcher, "finish", result)
        if config.report_dir is not None:
            from executive.reports.report import write_report

            write_report(config.report_dir, mission, result, tree, session, pictures=config.write_pictures)
    finally:
        log.close()
        session.close()
    return result


def _watchers(config: RunConfig) -> list[Any]:
    """The configured watchers, and the phase frames for report.html when a report is written."""
    watchers = list(config.watchers)
    if config.report_dir is not None and config.write_pictures:
        from executive.reports.phase_frames import PhaseFrames

        watchers.append(PhaseFrames(config.report_dir))
    return watchers


def _stop(
    tree: MissionTree, session: Session, observer: _Observer, log: RunLog, outcome: str, reason: str | None
) -> dict[str, Any]:
    """Stop everything; never raises (it runs while another error may be propagating)."""
    now = session.ctx.clock.now()
    if tree.root.status == Status.RUNNING:
        if outcome == "preempted":
            log.write("preempted", t=now, reason=reason)
        try:
            tree.root.stop(Status.INVALID)  # terminates the running skill: its motion stops
        except Exception as error:
            log.write("exception", t=now, error=f"stopping the tree: {type(error).__name__}: {error}")
        observer.after_tick(now)
        observer.preempted(now)
    try:
        facts = session.safe_stop(reason or outcome)
    except Exception as error:
        facts = {"error": f"{type(error).__name__}: {error}"}
    log.write("safe_stop", reason=reason or outcome, **facts)
    return facts
