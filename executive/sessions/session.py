"""What the runner runs a mission against: a `Session` (simulation or hardware).

A session owns the robot's context (`skills.context.RobotContext`: drivers, cameras, perception,
clock) and the passage of time. The runner ticks the tree, then calls `advance(period)`:

- in simulation (`executive.sessions.sim.SimSession`) that steps physics, the controller
  stand-ins and the driver cycles in lock-step on a `SimClock`, so runs are deterministic and
  faster than real time;
- on hardware (`executive.sessions.hardware.HardwareSession`) it sleeps on the wall clock until the next
  tick while the drivers' own threads keep their control loops and watchdogs running.

`safe_stop` must leave the robot stopped: base velocity zero, arm holding, and (in simulation)
time advanced until the base has come to rest, so a test can check it from the simulator.
"""

from __future__ import annotations

from typing import Any, Protocol


class RunError(RuntimeError):
    """The run could not start (bad world, robot config, ...); nothing moved."""


class Session(Protocol):
    """A robot (simulated or real) with its clock, for one run."""

    #: skills.context.RobotContext for the skills.
    ctx: Any
    #: Short description for the report ("simulation: kitchen, seed 3" / "hardware: b1-lab").
    description: str

    def advance(self, dt: float) -> None:
        """Let `dt` s of run time pass (lock-step in simulation, sleep on hardware)."""
        ...

    def safe_stop(self, reason: str) -> dict[str, Any]:
        """Stop the base and hold the arm now; return facts showing it stopped (velocities)."""
        ...

    def facts(self) -> dict[str, Any]:
        """Key facts for the progress display and the log (base pose, battery, ...)."""
        ...

    def ground_truth(self) -> dict[str, Any] | None:
        """Simulator ground truth for the report (held object and part, region under the
        robot, collisions, ...); None on hardware. Skills never see it."""
        ...

    def close(self) -> None:
        """Release transports, threads and the simulator."""
        ...
