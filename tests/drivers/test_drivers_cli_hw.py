"""`geff hw ...` against controller stand-ins on 127.0.0.1."""

from __future__ import annotations

import json

import numpy as np
import pytest

from executive.cli import main
from executive.cli.hw import parse_joint_list
from sim.kinematic_plant import KinematicArmPlant
from sim.standins import B1HighLevelController, Z1Controller


@pytest.fixture
def b1_standin():  # type: ignore[no-untyped-def]
    controller = B1HighLevelController.over_udp(("127.0.0.1", 0)).start()
    yield "127.0.0.1:%d" % controller.transport.local_address[1]
    controller.close()


@pytest.fixture
def z1_standin():  # type: ignore[no-untyped-def]
    controller = Z1Controller.over_udp(
        ("127.0.0.1", 0), plant=KinematicArmPlant(np.array([0, 0.5, -0.5, 0, 0, 0, 0.0]))
    ).start()
    yield "127.0.0.1:%d" % controller.transport.local_address[1], controller
    controller.close()


def run(capsys, *argv: str) -> tuple[int, str, str]:  # type: ignore[no-untyped-def]
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_b1_status_prints_decoded_state(capsys, b1_standin: str) -> None:  # type: ignore[no-untyped-def]
    code, out, err = run(capsys, "hw", "b1", "status", "--remote", b1_standin, "--local", "0")
    assert code == 0, err
    state = json.loads(out)
    for key in ("mode", "position", "rpy", "velocity", "yaw_speed", "soc", "foot_force", "body_height"):
        assert key in state
    assert state["soc"] == 80 and state["mode_name"] == "idle"


def test_b1_walk_clamps_and_says_so(capsys, b1_standin: str) -> None:  # type: ignore[no-untyped-def]
    code, out, err = run(
        capsys, "hw", "b1", "walk", "--remote", b1_standin, "--local", "0", "--vx", "3.0", "--duration", "0.5"
    )
    assert code == 0, err
    assert "clamped" in err and "1.2" in err
    state = json.loads(out)
    assert state["position"][0] > 0.1 and state["mode"] == 0


def test_b1_status_without_a_robot_fails_clearly(capsys) -> None:  # type: ignore[no-untyped-def]
    code, _, err = run(capsys, "hw", "b1", "status", "--remote", "127.0.0.1:9", "--local", "0", "--timeout", "0.2")
    assert code == 1 and "no HighState from 127.0.0.1:9" in err


def test_z1_status_move_passive(capsys, z1_standin) -> None:  # type: ignore[no-untyped-def]
    address, controller = z1_standin
    code, out, err = run(capsys, "hw", "z1", "status", "--remote", address, "--local", "0")
    assert code == 0, err
    assert json.loads(out)["state_name"] == "PASSIVE"
    code, out, err = run(capsys, "hw", "z1", "move", "--remote", address, "--local", "0",
                         "--q", "0.2,0.8,-0.7,0.1,0.0,0.3", "--gripper", "-0.5")  # fmt: skip
    assert code == 0, err
    state = json.loads(out)
    assert state["state_name"] == "JOINTCTRL"
    np.testing.assert_allclose(state["q"], [0.2, 0.8, -0.7, 0.1, 0.0, 0.3], atol=2e-3)
    assert state["gripper_q"] == pytest.approx(-0.5, abs=1e-3)
    code, out, err = run(capsys, "hw", "z1", "passive", "--remote", address, "--local", "0")
    assert code == 0, err
    assert json.loads(out)["state_name"] == "PASSIVE"


@pytest.mark.parametrize(
    "q,message",
    [("1,2,3", "need 6"), ("0,0.5,-0.5,0,x,0", "item 5"), ("0,5,-0.5,0,0,0", "joint2 = 5.0")],
)
def test_z1_move_rejects_bad_targets_before_moving(capsys, q: str, message: str) -> None:  # type: ignore[no-untyped-def]
    code, _, err = run(capsys, "hw", "z1", "move", "--remote", "127.0.0.1:9", "--local", "0", "--q", q)
    assert code == 2 and message in err  # invalid input


def test_hw_sim_runs_for_a_duration(capsys) -> None:  # type: ignore[no-untyped-def]
    code, _, err = run(capsys, "hw", "sim", "z1", "--listen", "127.0.0.1:0", "--duration", "0.1")
    assert code == 0 and "listening on 127.0.0.1:" in err


def test_parse_joint_list_reads_six_numbers() -> None:
    assert parse_joint_list("1, 2,3,4,5,6") == [1, 2, 3, 4, 5, 6]
