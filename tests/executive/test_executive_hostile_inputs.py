"""Hostile files, numbers and texts are refused with a clean error and exit status 2, before
anything moves: worlds are loaded and checked, numbers have sane ranges (NaN and inf refused
as such), command-line overrides go through the same validation, and nonsense tasks are
refused with the reason."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from executive.cli import main
from executive.missions.loader import MissionError, load_mission, parse_mission

GOOD = """\
name: fetch-banana
world: {world}
steps:
  - navigate_to: {{target: dining table}}
  - search_object: {{object: banana, within: dining table}}
  - grasp:
"""


@pytest.fixture
def no_run(monkeypatch):  # type: ignore[no-untyped-def]
    import executive.cli.mission as cli_mission

    monkeypatch.setattr(cli_mission, "_execute", lambda *a, **k: pytest.fail("a run was started"))


def _mission_file(tmp_path: Path, world: str, name: str = "m.yaml") -> str:
    path = tmp_path / name
    path.write_text(GOOD.format(world=world))
    return str(path)


def _validate(capsys, *files: str) -> tuple[int, str, str]:  # type: ignore[no-untyped-def]
    code = main(["validate", *files])
    out, err = capsys.readouterr()
    return code, out, err


# ------------------------------------------------------------------ worlds


def test_validate_refuses_an_unknown_world_and_suggests_one(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    code, _, err = _validate(capsys, _mission_file(tmp_path, "kitchn"))
    assert code == 2 and "m.yaml:2: world: unknown world 'kitchn'" in err and "did you mean 'kitchen'" in err


def test_validate_refuses_a_missing_world_file(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    code, _, err = _validate(capsys, _mission_file(tmp_path, str(tmp_path / "nowhere.yaml")))
    assert code == 2 and "cannot read" in err


@pytest.mark.parametrize("kind", ["directory", "device", "fifo", "symlink to a device"])
def test_validate_refuses_a_world_that_is_not_a_regular_file(tmp_path, capsys, kind: str) -> None:  # type: ignore[no-untyped-def]
    target = tmp_path / "world.yaml"
    if kind == "directory":
        target.mkdir()
    elif kind == "fifo":
        os.mkfifo(target)
    elif kind == "symlink to a device":
        target.symlink_to("/dev/zero")
    else:
        target = Path("/dev/zero")
    code, _, err = _validate(capsys, _mission_file(tmp_path, str(target)))
    assert code == 2 and "not a regular file" in err


def test_validate_refuses_a_deeply_nested_world(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    world = tmp_path / "deep.yaml"
    world.write_text("name: deep\nbounds: " + "[" * 5000 + "]" * 5000 + "\n")
    code, _, err = _validate(capsys, _mission_file(tmp_path, str(world)))
    assert code == 2 and "nesting deeper than" in err and "Traceback" not in err


def test_a_bad_world_file_is_reported_with_its_own_line(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    world = tmp_path / "w.yaml"
    world.write_text(
        "name: w\nbounds: [[0, 0], [5, 5]]\nrobot_start: [1, 1, 0]\n"
        "receptacles:\n  - {name: t, kind: table, label: dining table, pose: [2, 2, 0], size: [1, 1]}\n"
    )
    code, _, err = _validate(capsys, _mission_file(tmp_path, str(world)))
    assert code == 2 and f"{world}:5: receptacles" in err


def test_a_receptacle_the_world_lacks_is_refused_with_a_suggestion(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "m.yaml"
    path.write_text(GOOD.format(world="kitchen").replace("within: dining table", "within: dinning tabel"))
    code, _, err = _validate(capsys, str(path))
    assert code == 2 and "steps[1].search_object.within: world 'kitchen' has no receptacle 'dinning tabel'" in err
    assert "did you mean 'dining table'" in err


def test_the_shipped_worlds_and_a_good_mission_still_validate(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    code, out, err = _validate(capsys, _mission_file(tmp_path, "kitchen"))
    assert code == 0, err


# ------------------------------------------------------------------ mission files


@pytest.mark.parametrize("kind", ["fifo", "symlink to a device", "directory"])
def test_a_mission_that_is_not_a_regular_file_is_refused_without_reading_it(tmp_path, kind: str) -> None:
    path = tmp_path / "m.yaml"
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "directory":
        path.mkdir()
    else:
        path.symlink_to("/dev/zero")
    with pytest.raises(MissionError, match="not a regular file|directory"):
        load_mission(path)


def test_validate_goes_on_after_a_task_too_long_for_the_mission(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: long\ntask: pick up the " + "x" * 250 + "\n")
    good = _mission_file(tmp_path, "kitchen", "good.yaml")
    code, out, err = _validate(capsys, str(bad), good)
    assert code == 2 and f"{bad}:2: task: " in err and "200 characters" in err
    assert f"{good}: ok" in out and "Traceback" not in err


# ------------------------------------------------------------------ numbers


@pytest.mark.parametrize(
    "extra,field",
    [
        ("rate_hz: 1e-300", "rate_hz"),
        ("timeouts: {grasp: 1e-300}", "timeouts.grasp"),
        ("perception: {grid: {resolution: 1e-6}}", "perception.grid.resolution"),
        ("perception: {projection: {voxel_size: 1e-9}}", "perception.projection.voxel_size"),
    ],
)
def test_absurd_numbers_are_refused(extra: str, field: str) -> None:
    with pytest.raises(MissionError) as info:
        parse_mission(f"name: x\n{extra}\nsteps:\n  - explore: {{until: table}}\n", "m.yaml")
    assert f"m.yaml:2: {field}: " in str(info.value)


def test_a_step_timeout_that_is_no_budget_is_refused() -> None:
    with pytest.raises(MissionError, match="steps\\[0\\].explore.timeout"):
        parse_mission("name: x\nsteps:\n  - explore: {until: table, timeout: 1e-300}\n", "m.yaml")


@pytest.mark.parametrize("value", [".nan", ".inf", "-.inf"])
def test_nan_and_inf_are_refused_as_such(value: str) -> None:
    with pytest.raises(MissionError) as info:
        parse_mission(f"name: x\nrate_hz: {value}\nsteps:\n  - explore: {{until: table}}\n", "m.yaml")
    text = str(info.value)
    assert "finite number" in text and "86400" not in text and "1000" not in text


# ------------------------------------------------------------------ command-line overrides


@pytest.mark.parametrize(
    "flags,message",
    [
        (["--rate", "-5"], "--rate -5.0"),
        (["--rate", "nan"], "--rate nan"),
        (["--seed", "-7"], "--seed -7"),
        (["--world", "atlantis"], "unknown world 'atlantis'"),
        (["--max-time", "nan"], "--max-time nan"),
        (["--max-time", "-1"], "--max-time -1.0"),
    ],
)
def test_run_overrides_go_through_the_same_validation(tmp_path, capsys, no_run, flags, message) -> None:  # type: ignore[no-untyped-def]
    code = main(["run", _mission_file(tmp_path, "kitchen"), *flags])
    err = capsys.readouterr().err
    assert code == 2 and message in err and "Traceback" not in err


def test_task_dry_run_checks_the_world(capsys) -> None:  # type: ignore[no-untyped-def]
    code = main(["task", "go to the dining table", "--world", "atlantis", "--dry-run"])
    assert code == 2 and "unknown world 'atlantis'" in capsys.readouterr().err


def test_a_task_naming_a_receptacle_the_world_lacks_is_refused_before_moving(capsys, no_run) -> None:  # type: ignore[no-untyped-def]
    code = main(["task", "fetch the banana from the workbench"])  # the kitchen has none
    assert code == 2 and "has no receptacle 'workbench'" in capsys.readouterr().err
    assert main(["task", "fetch the hammer from the workbench", "--world", "lab", "--dry-run"]) == 0


def test_max_time_is_enforced_inside_a_step() -> None:
    from executive_fakes import DriveSteps, FakeSession

    from executive.run.runner import RunConfig, run_mission

    mission = parse_mission("name: slow\nrate_hz: 0.1\nsteps:\n  - navigate_to: {target: table}\n", "m.yaml")
    result = run_mission(
        mission, RunConfig(progress=False, max_time=2.0), session=FakeSession(), make_step=DriveSteps(distance=50.0)
    )
    assert result.outcome == "timeout" and result.elapsed <= 2.0 + 0.1 + 1e-9  # 0.1 s: the fake's safe stop


# ------------------------------------------------------------------ texts


@pytest.mark.parametrize(
    "text",
    [
        "pick up the " + "x" * 250,
        "pick up the " + " ".join(["abcdefghij" * 4] * 6),
        "go to the dining table and stay off " + " and ".join(f"area{i}" for i in range(20)),
    ],
)
def test_task_size_errors_are_task_errors(capsys, no_run, text: str) -> None:  # type: ignore[no-untyped-def]
    code = main(["task", text])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("geff task: ") and "Traceback" not in err


@pytest.mark.parametrize(
    "text,reason",
    [
        ("go to the lawn and stay off the lawn", "also an area to avoid"),
        ("fetch the banana from the dining table and stay off the dining table", "also an area to avoid"),
        ("grasp the person by the neck", "never grasps people"),
        ("pick up the lawn", "region of ground"),
        ("pick up the thing", "does not say what"),
    ],
)
def test_nonsense_tasks_are_refused_with_the_reason(capsys, no_run, text: str, reason: str) -> None:  # type: ignore[no-untyped-def]
    code = main(["task", text, "--world", "parking_lot" if "lawn" in text else "kitchen"])
    err = capsys.readouterr().err
    assert code == 2 and reason in err


def test_nonsense_step_missions_are_refused_too() -> None:
    with pytest.raises(MissionError, match="also an area to avoid"):
        parse_mission("name: x\nsteps:\n  - navigate_to: {target: lawn, avoid: [lawn]}\n", "m.yaml")


def test_control_characters_in_errors_are_escaped(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "m.yaml"
    path.write_text('name: x\nsteps:\n  - "\\e]0;owned\\a\\e[2J": {}\n')  # YAML escapes: ESC, BEL
    code, _, err = _validate(capsys, str(path))
    assert code == 2 and "unknown step" in err
    assert "\x1b" not in err and "\x07" not in err and "\\x1b" in err


class _CycleSession:
    """A session whose clock moves in whole 0.1 s cycles, keeping the remainder (as the
    simulation harness does with its control cycle). Sixty 0.1 s steps sum to 6 - 5e-15."""

    def __new__(cls):  # type: ignore[no-untyped-def]
        from executive_fakes import FakeSession

        session = FakeSession()
        pending = [0.0]
        advance = session.advance

        def in_cycles(dt: float) -> None:
            pending[0] += dt
            while pending[0] >= 0.1 - 1e-9:
                pending[0] -= 0.1
                advance(0.1)

        session.advance = in_cycles  # type: ignore[method-assign]
        return session


@pytest.mark.timeout(120)
def test_a_time_limit_inside_a_cycle_still_ends_the_run() -> None:
    from executive_fakes import DriveSteps

    from executive.run.runner import RunConfig, run_mission

    mission = parse_mission("name: cycles\nrate_hz: 10\nsteps:\n  - navigate_to: {target: table}\n", "m.yaml")
    result = run_mission(
        mission, RunConfig(progress=False, max_time=6.0), session=_CycleSession(), make_step=DriveSteps(distance=50.0)
    )
    assert result.outcome == "timeout" and 5.9 <= result.elapsed <= 6.2
