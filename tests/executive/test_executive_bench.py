"""`geff bench executive` prints one JSON object with its headline keys."""

from __future__ import annotations

import json

from executive.cli import main


def test_the_executive_bench_reports_tick_times_of_the_full_and_the_bare_tree(capsys) -> None:  # type: ignore[no-untyped-def]
    assert main(["bench", "executive", "--ticks", "20", "--repeats", "2"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["tick_us"] > 0 and result["tick_us_bare"] > 0
    assert result["nodes"] > 20  # six steps, each wrapped, plus guard and mission timeout


def test_every_bench_says_how_loaded_the_machine_was(capsys) -> None:  # type: ignore[no-untyped-def]
    assert main(["bench", "executive", "--ticks", "5", "--repeats", "1"]) == 0
    load = json.loads(capsys.readouterr().out)["load_avg"]
    assert len(load["before"]) == len(load["after"]) == 3 and all(x >= 0 for x in load["before"] + load["after"])
