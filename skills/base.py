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
"""

from __future__ import annotations

import abc
from typing import Any, ClassVar

import py_trees
from py_trees.common import Access, Status

from drivers.messages import DriverError, DriverFaultError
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
        self.log("skill_start")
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
        except (SkillFailure, PerceptionError, Cancelled, DriverError) as error:
            return self.fail(str(error))
        if status == Status.SUCCESS:
            self.log("skill_success")
        return status

    def terminate(self, new_status: Status) -> None:
        self._cancel_jobs()
        if self.uses_base:
            self.ctx.base.stop()
        if self.uses_arm:
            self.ctx.arm.hold()
        if new_status == Status.INVALID:
            self.log("skill_preempted")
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
        self.bb.set(keys.FAILURE, {"skill": self.name, "reason": reason}, overwrite=True)
        self.log("skill_failure", reason=reason)
        return Status.FAILURE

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
            if isinstance(outcome.error, (PerceptionError, SkillFailure, Cancelled)):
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
        if self.ctx.health.estop.is_set():
            return "emergency stop"
        if self.uses_base:
            fault = self.ctx.base.fault()
            if fault:
                return f"base fault: {fault}"
        if self.uses_arm:
            fault = self.ctx.arm.fault()
            if fault:
                return f"arm fault: {fault}"
        return None
