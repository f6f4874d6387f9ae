"""No run is lost: a run that fails to start leaves the folder's earlier run as it was, a new
run keeps the earlier one as run.N.jsonl, and a second Ctrl-C cannot abort the safe stop."""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path
from typing import Any

import pytest
from executive_fakes import DriveSteps, FakeSession

from executive.missions.loader import parse_mission
from executive.run.runlog import read_log
from executive.run.runner import RunConfig, RunError, run_mission

MISSION = "name: kept\nrate_hz: 10\nsteps:\n  - navigate_to: {target: table}\n"


def _mission():  # type: ignore[no-untyped-def]
    return parse_mission(MISSION, "m.yaml")


def _run(folder: Path, **kw: Any):  # type: ignore[no-untyped-def]
    return run_mission(
        _mission(),
        RunConfig(report_dir=folder, progress=False, write_pictures=False),
        session=kw.pop("session", FakeSession()),
        make_step=kw.pop("make_step", DriveSteps()),
        **kw,
    )


def test_a_run_that_fails_to_start_leaves_the_earlier_run_untouched(tmp_path: Path) -> None:
    _run(tmp_path)
    log_before = (tmp_path / "run.jsonl").read_bytes()
    report_before = (tmp_path / "report.json").read_bytes()

    def broken(step, params, ctx):  # type: ignore[no-untyped-def]
        raise ValueError("cannot build")

    with pytest.raises(RunError):
        _run(tmp_path, make_step=broken)
    assert (tmp_path / "run.jsonl").read_bytes() == log_before
    assert (tmp_path / "report.json").read_bytes() == report_before
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith((".", "run"))) == ["run.jsonl"]


def test_a_new_run_keeps_the_earlier_one_numbered(tmp_path: Path) -> None:
    _run(tmp_path)
    first = (tmp_path / "run.jsonl").read_bytes()
    first_report = (tmp_path / "report.json").read_bytes()
    _run(tmp_path)
    _run(tmp_path)
    assert (tmp_path / "run.1.jsonl").read_bytes() == first
    assert (tmp_path / "report.1.json").read_bytes() == first_report
    assert (tmp_path / "run.2.jsonl").exists() and (tmp_path / "report.2.json").exists()
    assert read_log(tmp_path / "run.jsonl")[-1]["event"] == "run_end"
    umask = os.umask(0)
    os.umask(umask)
    assert (tmp_path / "run.jsonl").stat().st_mode & 0o777 == 0o666 & ~umask  # as open() would make it


class _SecondCtrlCDuringStop(FakeSession):
    """The operator presses Ctrl-C again while the robot is being stopped."""

    def safe_stop(self, reason: str) -> dict[str, Any]:
        os.kill(os.getpid(), signal.SIGINT)
        return super().safe_stop(reason)


def test_a_second_ctrl_c_during_the_safe_stop_is_noted_and_ignored(tmp_path: Path) -> None:
    session = _SecondCtrlCDuringStop()

    def first_ctrl_c(tick: int, s: FakeSession) -> None:
        if tick == 5:
            os.kill(os.getpid(), signal.SIGINT)

    result = _run(tmp_path, session=session, make_step=DriveSteps(distance=5.0), on_tick=first_ctrl_c)
    assert result.outcome == "preempted"
    assert session.base.cmd == (0.0, 0.0, 0.0) and session.closed
    kinds = [e["event"] for e in read_log(tmp_path / "run.jsonl")]
    assert kinds[-3:] == ["safe_stop", "interrupt_ignored", "run_end"]
    assert json.loads((tmp_path / "report.json").read_text())["outcome"] == "preempted"
