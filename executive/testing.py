"""pytest plugin: test skills (ours and users') against a mocked robot on simulated time.

Registered as the `geff` pytest plugin of the package (entry point `pytest11`), so any project
that installs geff-mm gets these fixtures:

- `geff_world` – the world name the robot is built in (default "lab"; override the fixture, or
  mark a test `@pytest.mark.geff_world("kitchen")`).
- `geff_robot` – a `MockRobot`: the MuJoCo world with the B1 and Z1 controller stand-ins talking
  to the real `B1Base` / `Z1Arm` drivers over in-memory transports, simulated head and wrist
  cameras (small images), a perception service on that world, and a `RobotContext` (`.ctx`)
  for skills, all in lock-step on one `SimClock`.
- `geff_faults` – a `FaultInjector` for that robot: e-stop, stale base state, arm motor error,
  arm disconnection, low battery, perception down, network faults (`network("loss=0.1")`).
- `tick_until(behaviour, robot, timeout=..., until=None)` – tick a behaviour (or tree) at the
  context's tick period, stepping the simulation between ticks, until it stops RUNNING (or
  `until(robot)` is true, or `timeout` simulated seconds pass); returns the final status.

Ground truth (`robot.truth`) is for assertions only; skills never see it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import pytest


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "geff_world(name): build the geff_robot fixture in this world")
    config.addinivalue_line("markers", "geff_start(x, y, yaw_deg): start the geff_robot there instead")


@dataclass
class MockRobot:
    """A simulated robot for skill tests. `ctx` goes to skills; the rest is for the test."""

    ctx: Any  # skills.context.RobotContext
    harness: Any  # sim.harness.SimHarness
    events: list[tuple[str, dict]] = field(default_factory=list)

    @property
    def clock(self) -> Any:
        return self.harness.clock

    @property
    def truth(self) -> Any:
        """The simulator's ground truth (`sim.ground_truth.GroundTruth`: object poses, held
        object and part, base pose, contacts). For assertions only."""
        return self.harness.ground_truth

    def step(self, seconds: float) -> None:
        """Advance the simulation (physics, stand-ins, driver cycles) by `seconds`."""
        self.harness.step(seconds)

    def event_names(self) -> list[str]:
        return [name for name, _ in self.events]


def build_mock_robot(
    world: str = "lab",
    seed: int = 0,
    image_size: tuple[int, int] = (160, 120),
    perception: dict | None = None,
    start: tuple[float, float, float] | None = None,
) -> MockRobot:
    """Build a `MockRobot` in `world` (see `geff sim worlds`) with small camera images.

    start: (x m, y m, yaw deg) to start the robot somewhere other than the world's start.
    """
    from sim.catalog import load_world
    from sim.harness import SimHarness
    from skills.context import build_context

    spec = load_world(world)
    if start is not None:
        spec = spec.model_copy(update={"robot_start": tuple(float(v) for v in start)})
    harness = SimHarness(spec, seed=seed, image_size=image_size)
    events: list[tuple[str, dict]] = []
    ctx = build_context(
        harness.base,
        harness.arm,
        harness.head_camera,
        harness.wrist_camera,
        SwitchablePerception(_perception(perception if perception is not None else KIT_PERCEPTION)),
        harness.clock,
        harness.T_base_arm,
        log=lambda name, fields: events.append((name, dict(fields))),
    )
    return MockRobot(ctx=ctx, harness=harness, events=events)


#: Perception for the kit's small images: 4 px teacher patches at 160x120 resolve about what
#: the default 8 px patches resolve at 320x240.
KIT_PERCEPTION: dict = {"teacher": {"patch_px": 4}}

_PERCEPTION_CACHE: dict[str, Any] = {}


def _perception(config: dict | None) -> Any:
    """A perception service for `config`, reused across tests (the text model loads once) and
    reset to an empty map each time it is handed out."""
    import json

    from perception.service import make_perception

    key = json.dumps(config or {}, sort_keys=True)
    service = _PERCEPTION_CACHE.get(key)
    if service is None:
        service = _PERCEPTION_CACHE[key] = make_perception(config or {})
    service.reset()
    return service


class FaultInjector:
    """Faults a test can switch on, each reaching the skills the way the real one would."""

    def __init__(self, robot: MockRobot) -> None:
        self.robot = robot

    def estop(self) -> None:
        """The emergency stop button."""
        self.robot.ctx.health.trigger_estop()

    def base_state_stale(self) -> None:
        """The B1 controller stops answering: the driver's state watchdog faults."""
        self.robot.harness.b1_controller.faults.silent = True

    def arm_motor_error(self, joint: int = 2, bits: int = 1) -> None:
        """A Z1 motor reports error bits (1 phase over-current, 4 over-heat)."""
        self.robot.harness.z1_controller.faults.motor_error[joint] = bits

    def arm_disconnected(self, joint: int = 2) -> None:
        self.robot.harness.z1_controller.faults.connection[joint] = 1

    def battery(self, soc: float) -> None:
        """The B1 reports this state of charge, %."""
        import dataclasses

        controller = self.robot.harness.b1_controller
        controller.config = dataclasses.replace(controller.config, soc=int(soc))
        bms = getattr(controller, "_bms", None)  # the stand-in builds its BMS state once
        if bms is not None:
            controller._bms = dataclasses.replace(bms, soc=int(soc))

    def network(self, spec: str) -> list:
        """Network faults on both driver links from now on, e.g. "loss=0.1,delay=5ms,corrupt=0.01"
        (see `executive.run.faults`); returns the `FaultyTransport` wrappers (their `injected`)."""
        from executive.run.faults import apply_faults, parse_faults

        return apply_faults(self.robot.harness, parse_faults(spec), self.robot.harness.seed)

    def perception_down(self) -> None:
        """Every perception call raises PerceptionUnavailable from now on."""
        self.robot.ctx.perception.down = True


class SwitchablePerception:
    """Forwards to a perception service until `down` is set; then every call raises
    `PerceptionUnavailable`, as a remote service that stopped answering would."""

    def __init__(self, service: Any) -> None:
        self.service = service
        self.down = False

    def __getattr__(self, name: str) -> Any:
        target = getattr(self.service, name)
        if not callable(target):
            return target

        def call(*args: Any, **kwargs: Any) -> Any:
            if self.down:
                from perception.types import PerceptionUnavailable

                raise PerceptionUnavailable(f"perception service: no reply to {name} (injected)")
            return target(*args, **kwargs)

        return call


def tick_until(
    behaviour: Any, robot: MockRobot, timeout: float = 60.0, until: Callable[[MockRobot], bool] | None = None
) -> Any:
    """Tick `behaviour` every `tick_period` s of simulated time, stepping the robot in between,
    until it is no longer RUNNING, `until(robot)` holds, or `timeout` s pass. Returns the status."""
    from py_trees.common import Status

    dt = robot.ctx.config.tick_period
    deadline = robot.clock.now() + timeout
    while True:
        behaviour.tick_once()
        if behaviour.status != Status.RUNNING or (until is not None and until(robot)):
            return behaviour.status
        if robot.clock.now() >= deadline:
            return behaviour.status
        robot.step(dt)


@pytest.fixture
def geff_world(request: pytest.FixtureRequest) -> str:
    """The world `geff_robot` is built in: "lab", or the test's `geff_world` marker."""
    marker = request.node.get_closest_marker("geff_world")
    return str(marker.args[0]) if marker else "lab"


@pytest.fixture
def geff_robot(geff_world: str, request: pytest.FixtureRequest):
    """A `MockRobot` in `geff_world`: sim, stand-ins, real drivers, cameras, perception, ctx."""
    import py_trees

    py_trees.blackboard.Blackboard.clear()
    start = request.node.get_closest_marker("geff_start")
    robot = build_mock_robot(geff_world, start=tuple(start.args) if start else None)
    yield robot
    robot.ctx.worker.shutdown()
    close = getattr(robot.harness, "close", None)
    if callable(close):
        close()
    py_trees.blackboard.Blackboard.clear()


@pytest.fixture
def geff_faults(geff_robot: MockRobot) -> FaultInjector:
    """Fault injection for `geff_robot`."""
    return FaultInjector(geff_robot)


@pytest.fixture(name="tick_until")
def tick_until_fixture() -> Callable[..., Any]:
    """`tick_until(behaviour, robot, timeout=60.0, until=None) -> Status` on simulated time."""
    return tick_until
