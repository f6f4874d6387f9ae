"""The command line's conventions: --version, exit statuses, -v/-q through logging, progress
lines when not on a terminal, no library progress bars."""

from __future__ import annotations

import logging
import os
import subprocess
import sys
from pathlib import Path

import pytest
from executive_fakes import DriveSteps, FakeSession

from executive.cli import main
from executive.cli.exit_codes import Exit
from executive.missions.loader import parse_mission
from executive.run.runner import PhaseResult, RunError, RunResult

ROOT = Path(__file__).resolve().parents[2]
GOOD = "name: m\nworld: kitchen\nsteps:\n  - navigate_to: {target: table}\n"


def _mission_file(tmp_path: Path, text: str = GOOD) -> str:
    path = tmp_path / "m.yaml"
    path.write_text(text)
    return str(path)


def test_version_prints_the_installed_version_and_exits_zero(capsys) -> None:  # type: ignore[no-untyped-def]
    from importlib import metadata

    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0
    assert capsys.readouterr().out.strip() == f"geff {metadata.version('geff-mm')}"


@pytest.mark.parametrize("argv", [["run"], ["run", "m.yaml", "--rate", "fast"], ["sim", "render"], ["nope"]])
def test_a_bad_command_line_is_invalid_input(argv: list[str]) -> None:
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == Exit.INVALID_INPUT == 2


def test_an_invalid_mission_or_task_is_invalid_input(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    bad = _mission_file(tmp_path, GOOD.replace("target", "targte"))
    assert main(["validate", bad]) == 2
    assert main(["run", bad]) == 2
    assert main(["tree", bad]) == 2
    assert main(["task", "make me a sandwich"]) == 2
    assert "targte" in capsys.readouterr().err


def _fake_result(outcome: str) -> RunResult:
    return RunResult(
        success=outcome == "success",
        reason=None if outcome == "success" else outcome,
        elapsed=1.0,
        wall_s=0.1,
        ticks=10,
        phases=[PhaseResult(0, "navigate_to", "success", 1, 0.0, 1.0)],
        outcome=outcome,
    )


@pytest.mark.parametrize(
    "outcome,code", [("success", 0), ("failure", 1), ("timeout", 1), ("exception", 1), ("preempted", 130)]
)
def test_the_exit_status_says_how_the_run_ended(tmp_path: Path, monkeypatch, outcome: str, code: int) -> None:  # type: ignore[no-untyped-def]
    import executive.run.runner as runner

    monkeypatch.setattr(runner, "run_mission", lambda mission, config: _fake_result(outcome))
    assert main(["run", _mission_file(tmp_path), "-q"]) == code


def test_a_run_that_cannot_start_exits_three(tmp_path: Path, monkeypatch, capsys) -> None:  # type: ignore[no-untyped-def]
    import executive.run.runner as runner

    def cannot(mission, config):  # type: ignore[no-untyped-def]
        raise RunError("cannot start: the perception backend has no checkpoint")

    monkeypatch.setattr(runner, "run_mission", cannot)
    assert main(["run", _mission_file(tmp_path)]) == Exit.CANNOT_START == 3
    assert "cannot start" in capsys.readouterr().err


def test_ctrl_c_outside_a_run_exits_130(monkeypatch, capsys) -> None:  # type: ignore[no-untyped-def]
    import executive.cli.mission as cli_mission

    def interrupted(args):  # type: ignore[no-untyped-def]
        raise KeyboardInterrupt

    monkeypatch.setattr(cli_mission, "_validate", interrupted)
    assert main(["validate", "x.yaml"]) == 130


@pytest.mark.parametrize(
    "argv,level", [([], logging.INFO), (["-q"], logging.WARNING), (["-v"], logging.DEBUG), (["-vv"], logging.DEBUG)]
)
def test_v_and_q_set_the_logging_level_before_or_after_the_command(tmp_path: Path, argv, level, capsys) -> None:  # type: ignore[no-untyped-def]
    good = _mission_file(tmp_path)
    for args in (argv + ["validate", good], ["validate", good] + argv):
        assert main(args) == 0
        assert logging.getLogger("executive").getEffectiveLevel() == level
        assert logging.getLogger("geff.progress").getEffectiveLevel() == level


def test_quiet_hides_the_phase_lines_and_keeps_the_outcome(tmp_path: Path, monkeypatch, capsys) -> None:  # type: ignore[no-untyped-def]
    import executive.run.runner as runner

    monkeypatch.setattr(runner, "run_mission", lambda mission, config: _fake_result("success"))
    assert main(["run", _mission_file(tmp_path)]) == 0
    loud = capsys.readouterr()
    assert "navigate_to" in loud.err and "succeeded" in loud.out
    assert main(["-q", "run", _mission_file(tmp_path)]) == 0
    quiet = capsys.readouterr()
    assert quiet.err == "" and "succeeded" in quiet.out


def test_without_a_terminal_a_long_step_still_prints_lines(caplog) -> None:  # type: ignore[no-untyped-def]
    from executive.cli.progress import Progress
    from executive.run.tree import build_tree

    mission = parse_mission(GOOD, "m.yaml")
    session = FakeSession()
    tree = build_tree(mission, session.ctx, make_step=DriveSteps())
    tree.root.tick_once()
    with caplog.at_level(logging.INFO, logger="geff.progress"):
        with Progress(mission, tree, terminal=False, line_every_s=0.0) as progress:
            for t in range(5):  # one step running all along: no step change after the first
                progress.update(float(t), session, None)
    lines = [r.getMessage() for r in caplog.records if r.name == "geff.progress"]
    assert len(lines) == 5
    assert "1 navigate_to" in lines[0] and "(running)" in lines[-1] and "base x" in lines[-1]


def test_a_progress_line_comes_only_after_its_interval(caplog) -> None:  # type: ignore[no-untyped-def]
    from executive.cli.progress import Progress
    from executive.run.tree import build_tree

    mission = parse_mission(GOOD, "m.yaml")
    session = FakeSession()
    tree = build_tree(mission, session.ctx, make_step=DriveSteps())
    tree.root.tick_once()
    with caplog.at_level(logging.INFO, logger="geff.progress"):
        with Progress(mission, tree, terminal=False, line_every_s=3600.0) as progress:
            for t in range(50):
                progress.update(float(t), session, None)
    assert len([r for r in caplog.records if r.name == "geff.progress"]) == 1  # the step change only


def test_a_tick_that_takes_long_still_gets_a_line(caplog) -> None:  # type: ignore[no-untyped-def]
    import time

    from executive.cli.progress import Progress
    from executive.run.tree import build_tree

    mission = parse_mission(GOOD, "m.yaml")
    session = FakeSession()
    tree = build_tree(mission, session.ctx, make_step=DriveSteps())
    tree.root.tick_once()
    with caplog.at_level(logging.INFO, logger="geff.progress"):
        with Progress(mission, tree, terminal=False, line_every_s=1.0) as progress:
            progress.update(0.0, session, None)
            time.sleep(2.6)  # one long tick: no update() call meanwhile
    lines = [r.getMessage() for r in caplog.records if r.name == "geff.progress"]
    assert any("one tick for" in line and "1 navigate_to" in line for line in lines), lines


@pytest.mark.slow
def test_quiet_keeps_the_text_models_loading_bar_off_stderr() -> None:
    """The sentence-transformers load draws tqdm's "Loading weights" unless geff's logging is set."""
    code = (
        "from executive.cli.logs import configure; configure(-1);"
        "from perception.text import sentence_transformer_encoder as s; print(s().dim)"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT), "HF_HUB_OFFLINE": "1"}
    env.pop("HF_HUB_DISABLE_PROGRESS_BARS", None)
    env.pop("TQDM_DISABLE", None)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=240, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "384"
    assert "Loading weights" not in done.stderr and "it/s" not in done.stderr, done.stderr
