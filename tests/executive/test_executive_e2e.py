"""End to end in simulation: the real skills, motion, perception, drivers and MuJoCo world.

Success is checked from the simulator's ground truth (what the gripper holds and by which part,
where the base is, which ground it drove on), never from the tree's own status alone.
"""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path

import pytest

from executive.language.parser import mission_from_task
from executive.missions.loader import load_mission
from executive.run.runlog import read_log
from executive.run.runner import RunConfig, run_mission

MISSIONS = Path(__file__).resolve().parents[2] / "missions"
SMALL = None  # the harness default camera images, as `geff run` uses

pytestmark = pytest.mark.slow


@pytest.fixture(autouse=True)
def offline(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")


def config(tmp_path: Path, **kwargs) -> RunConfig:  # type: ignore[no-untyped-def]
    return RunConfig(report_dir=tmp_path, progress=False, image_size=SMALL, **kwargs)


def test_the_readme_task_grasps_the_mug_by_its_handle_in_the_kitchen(tmp_path: Path) -> None:
    mission = mission_from_task("grasp the mug by its handle on the kitchen counter", world="kitchen")
    result = run_mission(mission, config(tmp_path))
    truth = result.ground_truth
    assert truth is not None
    assert truth["held"] is not None, result.reason
    assert truth["held"]["object"] == "mug" and truth["held"]["parts"] == ["handle"]
    assert truth["held"]["lifted_m"] >= 0.03
    assert result.success and truth["task_success"] and truth["belief_agrees"]
    report = json.loads((tmp_path / "report.json").read_text())
    assert all(report["phase_success"].values())
    held = report["ground_truth"]["held"]  # both jaws on the handle, in an opposing pinch
    assert held["jaws"]["fixed"]["part"] == held["jaws"]["moving"]["part"] == "handle"
    assert held["pinch_angle_deg"] >= 150.0


def test_semantic_navigation_reaches_the_car_and_keeps_off_the_lawn(tmp_path: Path) -> None:
    mission = load_mission(MISSIONS / "lawn_navigation.yaml")
    result = run_mission(mission, config(tmp_path))
    truth = result.ground_truth
    assert truth is not None and truth["checks"]["reached_target"], result.reason
    assert truth["avoid_time_fraction"]["lawn"] <= 0.05
    assert truth["avoid_path_fraction"]["lawn"] <= 0.02 and truth["checks"]["stayed_off"]
    assert sum(truth["region_path_m"].values()) == pytest.approx(truth["path_length_m"], abs=0.01)
    assert result.success


def test_one_seed_twice_writes_the_same_log(tmp_path: Path) -> None:
    mission = load_mission(MISSIONS / "fetch_banana.yaml").model_copy(update={"seed": 3})
    logs = []
    for name in ("first", "second"):
        run_mission(mission, config(tmp_path / name, max_time=6.0, write_pictures=False))
        logs.append((tmp_path / name / "run.jsonl").read_bytes())
    assert logs[0] == logs[1]
    assert len(logs[0].splitlines()) > 20


def test_ctrl_c_mid_mission_leaves_the_robot_stopped_and_the_log_whole(tmp_path: Path) -> None:
    mission = load_mission(MISSIONS / "fetch_banana.yaml")
    moving: list[float] = []

    def press_ctrl_c(tick: int, session) -> None:  # type: ignore[no-untyped-def]
        speed = abs(session.world.base_velocity()[0]) + abs(session.world.base_velocity()[2])
        if tick > 10 and speed > 0.05 and not moving:
            moving.append(speed)
            os.kill(os.getpid(), signal.SIGINT)

    result = run_mission(mission, config(tmp_path, max_time=30.0), on_tick=press_ctrl_c)
    assert moving, "the robot never moved, so nothing was pre-empted"
    assert result.outcome == "preempted"
    vx, vy, wz = result.safe_stop["base_velocity"]  # measured in the simulator after the stop
    assert abs(vx) < 0.02 and abs(vy) < 0.02 and abs(wz) < 0.05
    assert result.safe_stop["arm_moving"] is False
    events = read_log(tmp_path / "run.jsonl")
    assert len(events) == len((tmp_path / "run.jsonl").read_text().splitlines())  # every line whole
    kinds = [e["event"] for e in events]
    assert "preempted" in kinds and kinds[-2:] == ["safe_stop", "run_end"]


def test_the_missions_start_pose_places_the_robot_in_the_simulator(tmp_path: Path) -> None:
    from executive.missions.loader import parse_mission

    mission = parse_mission(
        "name: start\nworld: kitchen\nstart: {x: 3.0, y: 1.5, yaw: 57.29578}\n"
        "steps:\n  - explore: {until: dining table}\n",
        "start.yaml",
    )
    result = run_mission(mission, config(tmp_path, max_time=0.2, write_pictures=False))
    assert result.outcome == "timeout"
    x, y, yaw = result.trajectory[0]
    assert abs(x - 3.0) < 0.02 and abs(y - 1.5) < 0.02 and abs(yaw - 1.0) < 0.05


def test_the_readme_command_runs_in_the_kitchen_and_ends_with_the_reports_location(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    from executive.cli import main

    code = main(
        [
            "task",
            "grasp the mug by its handle on the kitchen counter",
            "--report",
            str(tmp_path / "demo"),
            "--max-time",
            "1",
            "--quiet",
        ]
    )
    out = capsys.readouterr().out.strip().splitlines()
    assert code == 1  # one simulated second is not enough to grasp anything
    assert out[-1] == f"report: {tmp_path / 'demo' / 'report.json'}"
    report = json.loads((tmp_path / "demo" / "report.json").read_text())
    assert report["outcome"] == "timeout" and report["mission"]["world"] == "kitchen"
    assert report["session"].startswith("simulation: kitchen")
