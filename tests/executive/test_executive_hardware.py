"""`--robot ROBOT.yaml`: the hardware config is validated like a mission; nothing moves on error."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from executive.missions.loader import MissionError, parse_mission
from executive.run.runner import RunConfig, RunError, run_mission
from executive.sessions.hardware import load_robot_config

ROBOT = """\
name: b1-lab
base: {remote: 192.168.123.220:8082, local: 0.0.0.0:8090}
arm: {remote: 127.0.0.1:8071}
T_base_arm: {xyz: [0.2, 0.0, 0.1], rpy_deg: [0, 0, 90]}
cameras:
  head: {driver: realsense, serial: "123", T_base_cam: {xyz: [0.35, 0, 0.25]}, intrinsics: {fx: 610, fy: 610, cx: 320, cy: 240}}
"""


def test_a_robot_config_gives_addresses_ports_and_camera_poses(tmp_path: Path) -> None:
    path = tmp_path / "robot.yaml"
    path.write_text(ROBOT)
    config = load_robot_config(path)
    assert config.base.remote == ("192.168.123.220", 8082) and config.base.local == ("0.0.0.0", 8090)
    assert config.arm.local is None  # bind the interface that reaches the remote, not 0.0.0.0
    T = config.T_base_arm.matrix()
    assert np.allclose(T[:3, 3], [0.2, 0.0, 0.1]) and np.allclose(T[:3, 0], [0, 1, 0], atol=1e-12)
    assert config.cameras["head"].intrinsics.fx == 610


def test_robot_config_errors_name_file_line_and_field(tmp_path: Path) -> None:
    path = tmp_path / "robot.yaml"
    path.write_text(
        ROBOT.replace("192.168.123.220:8082", "nowhere").replace("serial:", "serail:").replace("  head:", "  hed:")
    )
    with pytest.raises(MissionError) as info:
        load_robot_config(path)
    text = str(info.value)
    assert f"{path}:2: base.remote: expected HOST:PORT" in text
    assert f"{path}:6: cameras.hed" in text


def test_run_with_a_robot_whose_parts_cannot_open_fails_before_anything_moves(tmp_path: Path) -> None:
    path = tmp_path / "robot.yaml"
    path.write_text(ROBOT)
    mission = parse_mission("name: x\nsteps:\n  - explore: {until: table}\n", "m.yaml")
    with pytest.raises(RunError) as info:
        run_mission(mission, RunConfig(robot_config=path, progress=False))
    assert "cameras.head" in str(info.value) or "hardware support" in str(info.value)
