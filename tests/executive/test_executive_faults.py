"""Network faults as a user feature: `geff run --faults ...` and `geff_faults.network(...)`."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from executive.cli import main
from executive.run.faults import FaultSpecError, parse_faults
from executive.run.runlog import read_log


def test_a_fault_spec_parses_into_both_directions_config() -> None:
    spec = parse_faults("loss=0.1,delay=5ms,corrupt=0.01")
    c = spec.config
    assert (c.drop, c.corrupt, c.delay, c.delay_s) == (0.1, 0.01, 1.0, (0.005, 0.005))
    assert parse_faults("delay=2-10ms,seed=4").config.delay_s == (0.002, 0.01)
    assert parse_faults("delay=2-10ms,seed=4").seed == 4
    assert parse_faults("duplicate=0.5,delay=0.01s").config.delay_s == (0.01, 0.01)


@pytest.mark.parametrize(
    "text,message",
    [
        ("loss=2", "must be in"),
        ("loss=nan", "must be in"),
        ("delay=fast", "duration"),
        ("jitter=1", "unknown key"),
        ("loss", "key=value"),
        ("", "no fault"),
        ("delay=10s", "at most"),
        ("loss=0.1,loss=0.2", "twice"),
        ("delay=9-2ms", "low end"),
    ],
)
def test_a_bad_fault_spec_names_the_bad_item(text: str, message: str) -> None:
    with pytest.raises(FaultSpecError, match=message):
        parse_faults(text)


@settings(max_examples=200, deadline=None)
@given(st.text(alphabet="lossdelaycorruptseedm=,.-0123456789 x", max_size=40))
def test_any_spec_either_parses_to_valid_probabilities_or_is_a_spec_error(text: str) -> None:
    try:
        config = parse_faults(text).config
    except FaultSpecError:
        return
    for p in (config.drop, config.corrupt, config.duplicate, config.delay):
        assert math.isfinite(p) and 0.0 <= p <= 1.0


MISSION = """\
name: faulty
world: kitchen
steps:
  - explore: {until: dining table, timeout: 3}
"""


def test_geff_run_refuses_a_bad_fault_spec_before_anything_moves(tmp_path: Path, capsys, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    import executive.cli.mission as cli_mission

    monkeypatch.setattr(cli_mission, "_execute", lambda *a, **k: pytest.fail("a run was started"))
    mission = tmp_path / "m.yaml"
    mission.write_text(MISSION)
    assert main(["run", str(mission), "--faults", "loss=7"]) == 2
    assert "--faults loss=7" in capsys.readouterr().err
    assert main(["run", str(mission), "--faults", "loss=0.1", "--robot", str(tmp_path / "r.yaml")]) == 2
    assert "simulation only" in capsys.readouterr().err


def test_geff_run_with_faults_runs_the_simulation_through_faulty_links(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    mission = tmp_path / "m.yaml"
    mission.write_text(MISSION)
    report = tmp_path / "report"
    main(["run", str(mission), "--quiet", "--report", str(report), "--max-time", "2",
          "--faults", "loss=0.1,delay=5ms,corrupt=0.01"])  # fmt: skip
    events = read_log(report / "run.jsonl")
    assert "faults loss=0.1,delay=5ms,corrupt=0.01" in events[0]["session"]
    assert events[-2]["event"] == "safe_stop" and events[-1]["event"] == "run_end"
    faults = [e for e in events if e["event"] == "driver_fault" and e.get("fault")]
    assert faults == [], faults  # 10 % loss, 5 ms late, 1 % corrupt: the watchdogs stay quiet


def test_the_geff_faults_fixture_puts_faulty_links_under_the_drivers(geff_robot, geff_faults) -> None:  # type: ignore[no-untyped-def]
    links = geff_faults.network("loss=0.1,delay=5ms,corrupt=0.01,seed=3")
    base = geff_robot.harness.base
    geff_robot.step(0.1)
    start = base.state.x
    for _ in range(100):  # 2 s at 0.3 m/s, the command repeated as a skill would
        base.set_velocity(0.3, 0.0, 0.0)
        geff_robot.step(0.02)
    assert base.fault is None and base.state.x - start > 0.3
    injected = links[0].injected
    assert injected["dropped"] > 0 and injected["tx_delayed"] > 0
    assert injected["tx_corrupted"] + injected["rx_corrupted"] > 0


def test_bench_missions_passes_its_faults_to_every_trial(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    from executive.bench import missions as bench
    from executive.sessions.sim import SimSession

    monkeypatch.delenv("GEFF_SIM_FAULTS", raising=False)  # restored after the test
    seen: list[object] = []

    def no_session(mission, *args, faults=None, **kwargs):  # type: ignore[no-untyped-def]
        seen.append(faults)
        raise RuntimeError("no simulation in this test")

    monkeypatch.setattr(SimSession, "open", staticmethod(no_session))
    monkeypatch.setattr(bench, "frame_to_answer", lambda perception, size: 0.1)
    summary = bench.main(
        ["--suite", "quick", "--only", "parking lot", "--faults", "loss=0.1", "--out", str(tmp_path / "r.json")]
    )
    assert seen and set(seen) == {"loss=0.1"} and summary["faults"] == "loss=0.1"
    with pytest.raises(SystemExit):
        bench.main(["--faults", "loss=3", "--out", str(tmp_path / "r.json")])
