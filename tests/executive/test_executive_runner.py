"""The runner's tick loop, run log, safe stop and report, against a kinematic fake robot."""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path

from executive_fakes import DriveSteps, FakeSession

from executive.missions.loader import parse_mission
from executive.run.runlog import read_log
from executive.run.runner import RunConfig, run_mission

MISSION = """\
name: runner-test
rate_hz: 10
steps:
  - navigate_to: {target: table}
  - search_object: {object: mug, within: table}
  - grasp:
"""


def mission(text: str = MISSION):  # type: ignore[no-untyped-def]
    return parse_mission(text, "m.yaml")


def test_a_mission_runs_to_success_and_writes_its_report(tmp_path: Path) -> None:
    session = FakeSession()
    result = run_mission(
        mission(), RunConfig(report_dir=tmp_path, progress=False), session=session, make_step=DriveSteps(distance=1.0)
    )
    assert result.success and result.outcome == "success"
    assert [p.status for p in result.phases] == ["success"] * 3
    # three steps and the object-level grasp's two preparing steps (wrist views, grasp plan),
    # 1 m each, checked from the fake's state
    assert abs(session.base.pose[0] - 5.0) < 0.2
    assert 9.5 <= result.elapsed <= 11.0  # 5 m at 0.5 m/s on the run clock
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["success"] is True and report["failed_phase"] is None
    assert report["phase_success"] == {"1_navigate_to": True, "2_search_object": True, "3_grasp": True}
    for name in ("run.jsonl", "tree.dot", "tree.svg", "map.png"):
        assert (tmp_path / name).stat().st_size > 0, name
    assert session.closed


def test_a_failing_phase_is_named_with_its_reason_in_the_report(tmp_path: Path) -> None:
    result = run_mission(
        mission(),
        RunConfig(report_dir=tmp_path, progress=False),
        session=FakeSession(),
        make_step=DriveSteps(failing={"search_object": "mug not found near table"}),
    )
    assert not result.success
    assert result.reason == "2 search_object: mug not found near table"
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["failed_phase"] == "2 search_object"
    assert report["phases"][1]["attempts"] == 2  # no recoveries: one retry by default
    assert report["phases"][2]["status"] == "not_run"


def test_the_log_has_one_event_per_status_change_and_ends_with_the_safe_stop(tmp_path: Path) -> None:
    run_mission(
        mission(), RunConfig(report_dir=tmp_path, progress=False), session=FakeSession(), make_step=DriveSteps()
    )
    events = read_log(tmp_path / "run.jsonl")
    assert events[0]["event"] == "run_start" and events[-1]["event"] == "run_end"
    assert [e["seq"] for e in events] == list(range(len(events)))
    changes = [(e["node"], e["to"]) for e in events if e["event"] == "status"]
    assert ("1 navigate_to", "RUNNING") in changes and ("1 navigate_to", "SUCCESS") in changes
    assert changes.count(("1 navigate_to", "RUNNING")) == 1  # changes only, not every tick
    assert [e["event"] for e in events[-2:]] == ["safe_stop", "run_end"]
    assert all("wall" not in key for e in events for key in e)


def test_one_seed_twice_writes_the_same_log(tmp_path: Path) -> None:
    for name in ("a", "b"):
        run_mission(
            mission(),
            RunConfig(report_dir=tmp_path / name, progress=False, write_pictures=False),
            session=FakeSession(),
            make_step=DriveSteps(),
        )
    assert (tmp_path / "a" / "run.jsonl").read_bytes() == (tmp_path / "b" / "run.jsonl").read_bytes()


def test_ctrl_c_mid_mission_stops_the_robot_and_leaves_the_log_whole(tmp_path: Path) -> None:
    session = FakeSession()
    seen_moving: list[bool] = []

    def interrupt(tick: int, s: FakeSession) -> None:
        if tick == 8:
            seen_moving.append(s.base.cmd[0] > 0)
            os.kill(os.getpid(), signal.SIGINT)

    result = run_mission(
        mission(),
        RunConfig(report_dir=tmp_path, progress=False),
        session=session,
        make_step=DriveSteps(distance=5.0),
        on_tick=interrupt,
    )
    assert seen_moving == [True]
    assert result.outcome == "preempted" and not result.success
    assert session.base.cmd == (0.0, 0.0, 0.0)  # stopped
    assert result.phases[0].status == "preempted"
    events = read_log(tmp_path / "run.jsonl")
    kinds = [e["event"] for e in events]
    assert "preempted" in kinds and kinds[-2:] == ["safe_stop", "run_end"]
    assert events[-2]["base_velocity"] == [0.0, 0.0, 0.0]
    assert json.loads((tmp_path / "report.json").read_text())["outcome"] == "preempted"


def test_an_exception_anywhere_stops_the_robot_and_is_reported(tmp_path: Path) -> None:
    session = FakeSession()

    def explode(tick: int, s: FakeSession) -> None:
        if tick == 5:
            raise RuntimeError("driver thread died")

    result = run_mission(
        mission(),
        RunConfig(report_dir=tmp_path, progress=False),
        session=session,
        make_step=DriveSteps(distance=5.0),
        on_tick=explode,
    )
    assert result.outcome == "exception" and "driver thread died" in (result.reason or "")
    assert session.base.cmd == (0.0, 0.0, 0.0)
    kinds = [e["event"] for e in read_log(tmp_path / "run.jsonl")]
    assert "exception" in kinds and kinds[-1] == "run_end"


def test_a_driver_fault_is_logged_and_the_guard_ends_the_mission(tmp_path: Path) -> None:
    session = FakeSession()

    def fault(tick: int, s: FakeSession) -> None:
        if tick == 4:
            s.base.fault_text = "state stale for 0.3 s"

    result = run_mission(
        mission(),
        RunConfig(report_dir=tmp_path, progress=False),
        session=session,
        make_step=DriveSteps(distance=5.0),
        on_tick=fault,
    )
    assert not result.success
    assert "base fault: state stale" in (result.reason or "")
    faults = [e for e in read_log(tmp_path / "run.jsonl") if e["event"] == "driver_fault"]
    assert faults and faults[0]["device"] == "base" and "stale" in faults[0]["fault"]
    assert session.base.cmd == (0.0, 0.0, 0.0)


def test_max_time_ends_a_run_that_would_go_on(tmp_path: Path) -> None:
    result = run_mission(
        mission(),
        RunConfig(report_dir=tmp_path, progress=False, max_time=2.0),
        session=FakeSession(),
        make_step=DriveSteps(distance=50.0),
    )
    assert result.outcome == "timeout" and 2.0 <= result.elapsed <= 2.2


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=25, deadline=None)
@given(interrupt_at=st.integers(1, 80), distance=st.floats(0.2, 3.0), failing=st.sampled_from([None, "search_object"]))
def test_whenever_ctrl_c_comes_the_robot_ends_stopped_and_the_log_whole(interrupt_at, distance, failing) -> None:  # type: ignore[no-untyped-def]
    session = FakeSession()

    def interrupt(tick: int, s: FakeSession) -> None:
        if tick == interrupt_at:
            os.kill(os.getpid(), signal.SIGINT)

    steps = DriveSteps(distance=distance, failing={failing: "not found"} if failing else {})
    result = run_mission(mission(), RunConfig(progress=False), session=session, make_step=steps, on_tick=interrupt)
    assert session.base.cmd == (0.0, 0.0, 0.0)
    assert result.outcome in ("preempted", "success", "failure")
    kinds = [e["event"] for e in result.events]
    assert kinds[0] == "run_start" and kinds[-2:] == ["safe_stop", "run_end"]
    assert [e["seq"] for e in result.events] == list(range(len(result.events)))
    assert session.closed


def test_a_step_the_skills_cannot_build_is_a_run_error_before_anything_moves() -> None:
    import pytest

    from executive.run.runner import RunError

    session = FakeSession()

    def broken(step, params, ctx):  # type: ignore[no-untyped-def]
        raise ValueError(f"step {step!r}: key 'speed' is unknown")

    with pytest.raises(RunError, match="cannot build the mission's tree: ValueError: step 'navigate_to'"):
        run_mission(mission(), RunConfig(progress=False), session=session, make_step=broken)
    assert session.base.cmd == (0.0, 0.0, 0.0) and session.closed


def test_a_phase_that_starts_and_ends_within_one_tick_is_still_recorded(tmp_path: Path) -> None:
    result = run_mission(
        mission(), RunConfig(progress=False), session=FakeSession(), make_step=DriveSteps(distance=0.0)
    )
    assert result.success
    assert [p.status for p in result.phases] == ["success"] * 3
    assert all(p.duration == 0.0 for p in result.phases)


class _DenyingJudgeSession(FakeSession):
    """A session whose ground truth says the task was not achieved, whatever the tree says."""

    def ground_truth(self):  # type: ignore[no-untyped-def]
        return {"checks": {"object_held": False}, "task_success": False}


def test_a_success_ground_truth_denies_is_recorded_as_belief_against_truth(tmp_path: Path) -> None:
    result = run_mission(
        mission(),
        RunConfig(report_dir=tmp_path, progress=False),
        session=_DenyingJudgeSession(),
        make_step=DriveSteps(distance=1.0),
    )
    assert result.success  # the robot believes it succeeded
    truth = json.loads((tmp_path / "report.json").read_text())["ground_truth"]
    assert truth["task_success"] is False and truth["robot_success"] is True
    assert truth["robot_outcome"] == "success" and truth["belief_agrees"] is False
