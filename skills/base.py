"""`Skill`: the lifecycle every GeFF skill shares.

A skill is a py_trees behaviour with:

- declared blackboard keys (`reads`, `writes`; skills/keys.py), registered READ/WRITE on a client
  named after the skill;
- `on_start()` (from `initialise`) and `step() -> Status` (from `update`) for the subclass;
- long work through `start_job` (skills/worker.py), cancelled on `terminate`;
- failure with a reason: `fail(reason)` sets `feedback_message`, writes `keys.FAILURE` and logs;
- safety in `update`: a driver fault of a device this skill uses, or the perception service
  becoming unreachable, stops motion at once and fails with the reason;
- `terminate` (success, failure or pre-emption) cancels its jobs and stops base and arm, so no
  skill leaves motion running after it stops being ticked.

The same lifecycle serves the reusable actions a skill is composed of (`Action`, skills/actions/)
and the root of such a composed skill (`SkillTree`): an action logs `action_*` events naming
its skill and itself and leaves the report's `keys.FAILURE` to its skill; the `SkillTree` checks
the skill's devices before ticking its subtree, fails with the reason of the action that failed,
and stops the skill's motion when it stops.
"""

from __future__ import annotations

import abc
from typing import Any, Callable, ClassVar

import py_trees
from py_trees.common import Access, Status

from drivers.messages import DriverError, DriverFaultError
from motion.planners import PlanningError
from perception.types import PerceptionError, PerceptionUnavailable
from skills import keys
from skills.context import RobotContext
from skills.worker import Cancelled, Job, JobOutcome, Work


def integrate_frame(skill: "Skill", frame: Any) -> bool:
    """`Skill.integrate` for helpers that hold a skill (PerceptionUnavailable still propagates)."""
    try:
        skill.ctx.perception.integrate(frame)
    except PerceptionUnavailable:
        raise
    except PerceptionError as error:
        skill.log("frame_rejected", frame=getattr(frame, "frame_id", "?"), reason=str(error))
        return False
    return True


class SkillFailure(Exception):
    """Raised inside `step` (or a job) to fail the skill with this message as the reason."""


class Skill(py_trees.behaviour.Behaviour):
    """Base class of the skills. Subclasses set `reads`, `writes`, `uses_base`, `uses_arm`."""

    #: Run-log event prefix: `skill_start`, `skill_success`, `skill_failure`, `skill_preempted`.
    kind: ClassVar[str] = "skill"
    reads: ClassVar[tuple[str, ...]] = ()
    writes: ClassVar[tuple[str, ...]] = ()
    uses_base: ClassVar[bool] = False
    uses_arm: ClassVar[bool] = False

    def __init__(self, name: str, ctx: RobotContext) -> None:
        super().__init__(name)
        self.ctx = ctx
        self.bb = self.attach_blackboard_client(name=name)
        for key in self.reads:
            self.bb.register_key(key, access=Access.READ)
        for key in (*self.writes, keys.FAILURE):
            self.bb.register_key(key, access=Access.WRITE)
        self._jobs: list[Job[Any]] = []
        self.started_at = 0.0
        self.failure_reason: str | None = None

    # -- the subclass's part ------------------------------------------------------------------

    def on_start(self) -> None:
        """Reset per-run state; called on the first tick of each run."""

    @abc.abstractmethod
    def step(self) -> Status:
        """One tick of work: RUNNING, SUCCESS, or FAILURE (via `fail`)."""

    def on_stop(self, new_status: Status) -> None:
        """Extra clean-up after motion was stopped and jobs cancelled."""

    # -- lifecycle ----------------------------------------------------------------------------

    def initialise(self) -> None:
        self._cancel_jobs()
        self.started_at = self.ctx.clock.now()
        self.failure_reason = None
        self.feedback_message = ""
        self.log(f"{self.kind}_start")
        self.on_start()

    def update(self) -> Status:
        fault = self._device_fault()
        if fault is not None:
            return self.fail(fault)
        if not self._devices_ready():
            return Status.RUNNING  # no state yet; the drivers' state watchdogs bound the wait
        try:
            status = self.step()
        except PerceptionUnavailable as error:
            self.ctx.health.perception_error = str(error)
            return self.fail(f"perception unreachable: {error}")
        except DriverFaultError as error:
            return self.fail(f"driver fault: {error}")
        except (SkillFailure, PlanningError, PerceptionError, Cancelled, DriverError) as error:
            return self.fail(str(error))
        if status == Status.SUCCESS:
            self.log(f"{self.kind}_success")
        return status

    def terminate(self, new_status: Status) -> None:
        self._cancel_jobs()
        if self.uses_base:
            self.ctx.base.stop()
        if self.uses_arm:
            self.ctx.arm.hold()
        if new_status == Status.INVALID:
            self.log(f"{self.kind}_preempted")
        self.on_stop(new_status)

    # -- helpers for subclasses ---------------------------------------------------------------

    def elapsed(self) -> float:
        """Simulated or wall seconds since this run of the skill started."""
        return self.ctx.clock.now() - self.started_at

    def fail(self, reason: str) -> Status:
        """Stop this skill's motion now, record why, and return FAILURE."""
        if self.uses_base:
            self.ctx.base.stop()
        if self.uses_arm:
            self.ctx.arm.hold()
        self.failure_reason = reason
        self.feedback_message = reason
        self.record_failure(reason)
        self.log(f"{self.kind}_failure", reason=reason)
        return Status.FAILURE

    def record_failure(self, reason: str) -> None:
        """Write `keys.FAILURE` = {skill, reason} for the runner's report."""
        self.bb.set(keys.FAILURE, {"skill": self.name, "reason": reason}, overwrite=True)

    def log(self, event: str, **fields: Any) -> None:
        self.ctx.log(event, {"skill": self.name, "t": self.ctx.clock.now(), **fields})

    def read(self, key: str, default: Any = None) -> Any:
        """A blackboard value, or `default` if nobody wrote it yet."""
        return self.bb.get(key) if self.bb.exists(key) else default

    def write(self, key: str, value: Any) -> None:
        self.bb.set(key, value, overwrite=True)

    def integrate(self, frame: Any) -> bool:
        """Add a frame to the map; a frame perception rejects (nothing valid in view, e.g. a wall
        closer than the depth range) is logged and skipped, not a failure. True if integrated."""
        return integrate_frame(self, frame)

    def write_path(self, path: Any) -> None:
        """Publish the base path being followed, if this skill declares `keys.BASE_PATH`."""
        if keys.BASE_PATH in self.writes:
            self.write(keys.BASE_PATH, path)

    def start_job(self, name: str, work: Work[Any]) -> Job[Any]:
        """Run `work(cancel_event)` on the context's worker; poll with `job_result`."""
        job = self.ctx.worker.submit(f"{self.name}.{name}", work)
        self._jobs.append(job)
        return job

    def job_result(self, job: Job[Any]) -> JobOutcome[Any] | None:
        """None while the job runs; its outcome once done (errors re-raised as failures)."""
        if not job.done:
            return None
        if job in self._jobs:
            self._jobs.remove(job)
        outcome = job.outcome()
        if outcome.error is not None:
            if isinstance(outcome.error, (PerceptionError, SkillFailure, PlanningError, Cancelled)):
                raise outcome.error
            raise SkillFailure(f"{job.name} failed: {type(outcome.error).__name__}: {outcome.error}")
        return outcome

    def _cancel_jobs(self) -> None:
        for job in self._jobs:
            job.cancel()
        self._jobs.clear()

    def _devices_ready(self) -> bool:
        """Every skill reads the base pose and most the arm's joints: wait for both states."""
        return all(getattr(device, "ready", lambda: True)() for device in (self.ctx.base, self.ctx.arm))

    def _device_fault(self) -> str | None:
        return device_fault(self.ctx, self.uses_base, self.uses_arm)


def device_fault(ctx: RobotContext, uses_base: bool, uses_arm: bool) -> str | None:
    """Why a behaviour using these devices must stop now (e-stop, driver fault), or None."""
    if ctx.health.estop.is_set():
        return "emergency stop"
    if uses_base:
        fault = ctx.base.fault()
        if fault:
            return f"base fault: {fault}"
    if uses_arm:
        fault = ctx.arm.fault()
        if fault:
            return f"arm fault: {fault}"
    return None


def reason_below(node: py_trees.behaviour.Behaviour) -> str | None:
    """The failure reason of the first failed behaviour at the deepest level below `node`: a
    behaviour's own `failure_reason`, else its failed children's (first first: a fallback over
    alternatives keeps the first alternative's reason), else its feedback message."""
    reason = getattr(node, "failure_reason", None)
    if reason:
        return str(reason)
    for child in getattr(node, "children", []):
        if child.status == Status.FAILURE:
            found = reason_below(child)
            if found:
                return found
    return node.feedback_message or None


class Key:
    """A blackboard key (skills/keys.py) as an action's goal: read when the action starts."""

    def __init__(self, name: str) -> None:
        self.name = name

    def __repr__(self) -> str:
        return f"Key({self.name!r})"


#: An action's goal: a value, a `Key` on the blackboard, or a callable returning the value, all
#: resolved in `initialise` (so one action instance serves every run of its subtree).
Source = Any


class Action(Skill):
    """A reusable behaviour inside a skill's subtree (skills/actions/), one concept each.

    The `Skill` lifecycle (device faults stop and fail it, its jobs are cancelled and its motion
    stopped on terminate), logging `action_start` / `action_success` / `action_failure` /
    `action_preempted` with `skill` (the owning `SkillTree`'s name, set when the tree is built)
    and `action` (its own name). Goals are `Source`s resolved by `resolve` in `on_start`.
    """

    kind: ClassVar[str] = "action"

    def __init__(self, name: str, ctx: RobotContext) -> None:
        super().__init__(name, ctx)
        self.skill_name: str | None = None

    def source(self, value: Source) -> Source:
        """Register a `Key` goal for reading; returns `value` (call in `__init__`)."""
        if isinstance(value, Key):
            self.bb.register_key(value.name, access=Access.READ)
        return value

    def resolve(self, value: Source) -> Any:
        """The goal's value now: a `Key`'s blackboard value (None if unset), a callable's result,
        else the value itself."""
        if isinstance(value, Key):
            return self.read(value.name)
        return value() if callable(value) else value

    def log(self, event: str, **fields: Any) -> None:
        self.ctx.log(
            event, {"skill": self.skill_name or self.name, "action": self.name, "t": self.ctx.clock.now(), **fields}
        )

    def record_failure(self, reason: str) -> None:
        """Inside a skill the skill records the failure it ends with; an action alone does."""
        if self.skill_name is None:
            super().record_failure(reason)


class Do(Action):
    """A small skill-specific action: `work()` runs each tick and returns a Status (raise
    `SkillFailure` to fail with its message). For decisions between the reusable actions."""

    def __init__(
        self,
        name: str,
        ctx: RobotContext,
        work: Callable[[], Status],
        start: Callable[[], None] | None = None,
        uses_base: bool = False,
    ) -> None:
        super().__init__(name, ctx)
        self._work = work
        self._start = start
        self.uses_base = uses_base

    def on_start(self) -> None:
        if self._start is not None:
            self._start()

    def step(self) -> Status:
        return self._work()


class SkillTree(py_trees.decorators.Decorator):
    """A skill composed of actions: the root of its subtree, what `SkillSpec.build` returns.

    Before each tick of the subtree the skill's devices are checked (e-stop, base or arm fault
    of a device it uses: stop and fail). On the subtree's failure it fails with the reason of
    the action that failed (`failure_reason`, `feedback_message`, `keys.FAILURE`, the
    `skill_failure` event); it logs `skill_start` / `skill_success` / `skill_preempted` like a
    leaf `Skill`, and stops the base / holds the arm it uses whenever it stops.
    """

    def __init__(
        self,
        name: str,
        ctx: RobotContext,
        child: py_trees.behaviour.Behaviour,
        reads: tuple[str, ...] = (),
        writes: tuple[str, ...] = (),
        uses_base: bool = False,
        uses_arm: bool = False,
        on_start: Callable[[], None] | None = None,
    ) -> None:
        super().__init__(name=name, child=child)
        self.ctx = ctx
        self.reads, self.writes = tuple(reads), tuple(writes)
        self.uses_base, self.uses_arm = uses_base, uses_arm
        self._on_start = on_start
        self.bb = self.attach_blackboard_client(name=name)
        for key in self.reads:
            self.bb.register_key(key, access=Access.READ)
        for key in (*self.writes, keys.FAILURE):
            self.bb.register_key(key, access=Access.WRITE)
        self.started_at = 0.0
        self.failure_reason: str | None = None
        for node in child.iterate():
            if isinstance(node, Action) and node.skill_name is None:
                node.skill_name = name

    def actions(self) -> list[Action]:
        """The actions of this skill's subtree, in tree order."""
        return [node for node in self.decorated.iterate() if isinstance(node, Action)]

    def current_action(self) -> str | None:
        """The name of the action running now (the deepest), None when none is."""
        running = [a for a in self.actions() if a.status == Status.RUNNING]
        return running[-1].name if running else None

    def initialise(self) -> None:
        self.started_at = self.ctx.clock.now()
        self.failure_reason = None
        self.feedback_message = ""
        self.log("skill_start")
        if self._on_start is not None:
            self._on_start()

    def tick(self):  # type: ignore[override]
        if self.status != Status.RUNNING:
            self.initialise()
        fault = device_fault(self.ctx, self.uses_base, self.uses_arm)
        if fault is None:
            yield from self.decorated.tick()
            new_status = self.update()
        else:
            new_status = self.fail(fault)
        if new_status != Status.RUNNING:
            self.stop(new_status)
        self.status = new_status
        yield self

    def update(self) -> Status:
        status = self.decorated.status
        if status == Status.FAILURE:
            return self.fail(reason_below(self.decorated) or "failed")
        if status == Status.SUCCESS:
            self.log("skill_success")
        return status

    def terminate(self, new_status: Status) -> None:
        if self.uses_base:
            self.ctx.base.stop()
        if self.uses_arm:
            self.ctx.arm.hold()
        if new_status == Status.INVALID:
            self.log("skill_preempted")

    def elapsed(self) -> float:
        """Seconds since this run of the skill started (its clock)."""
        return self.ctx.clock.now() - self.started_at

    def fail(self, reason: str) -> Status:
        """Stop this skill's motion now, record why, and return FAILURE."""
        if self.uses_base:
            self.ctx.base.stop()
        if self.uses_arm:
            self.ctx.arm.hold()
        self.failure_reason = reason
        self.feedback_message = reason
        self.bb.set(keys.FAILURE, {"skill": self.name, "reason": reason}, overwrite=True)
        self.log("skill_failure", reason=reason)
        return Status.FAILURE

    def log(self, event: str, **fields: Any) -> None:
        self.ctx.log(event, {"skill": self.name, "t": self.ctx.clock.now(), **fields})

    def read(self, key: str, default: Any = None) -> Any:
        return self.bb.get(key) if self.bb.exists(key) else default

    def write(self, key: str, value: Any) -> None:
        self.bb.set(key, value, overwrite=True)
