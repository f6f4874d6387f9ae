"""report.html: built from the report directory alone, self-contained, and shown by a real browser
(headless Chromium) with every section: outcome, failures, phases, map, tree, timeline, frames."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from browser import dump_dom, not_blank, screenshot
from executive_fakes import FakeSession, GradientCamera, looking_steps

from executive.missions.loader import parse_mission
from executive.reports.html import failure_lines, render_html, status_segments
from executive.run.runner import RunConfig, run_mission

MISSION = """\
name: html-test
steps:
  - navigate_to: {target: table}
  - search_object: {object: mug, within: table}
  - grasp:
"""


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("run")
    session = FakeSession()
    session.ctx.head_camera = GradientCamera()
    result = run_mission(
        parse_mission(MISSION, "m.yaml"),
        RunConfig(report_dir=out, progress=False),
        session=session,
        make_step=looking_steps(failing={"grasp": "nothing to grasp"}),
    )
    assert result.outcome == "failure"
    return out


def test_the_page_is_written_beside_the_report_and_needs_nothing_else(run_dir: Path) -> None:
    page = (run_dir / "report.html").read_text()
    assert not re.search(r"""(src|href)=['"](?!data:|#)""", page)  # every picture embedded
    assert "<script" not in page
    assert page.count("<tr class='row-") == 3
    assert "nothing to grasp" in page
    assert page.count("<figure class='frame'>") >= 4  # phases starting and ending, with frames
    assert page.count("class='seg ") >= 6


def test_the_page_can_be_rebuilt_from_the_directory(run_dir: Path) -> None:
    assert render_html(run_dir) == (run_dir / "report.html").read_text()


def test_status_segments_follow_the_log() -> None:
    events = [
        {"event": "status", "t": 0.0, "node": "a", "from": "INVALID", "to": "RUNNING"},
        {"event": "status", "t": 2.0, "node": "a", "from": "RUNNING", "to": "SUCCESS"},
        {"event": "status", "t": 2.0, "node": "b", "from": "INVALID", "to": "RUNNING"},
        {"event": "status", "t": 3.0, "node": "b", "from": "RUNNING", "to": "INVALID"},
        {"event": "plan", "t": 3.0},
    ]
    assert status_segments(events, 5.0) == [
        ("a", [(0.0, 2.0, "RUNNING"), (2.0, 5.0, "SUCCESS")]),
        ("b", [(2.0, 3.0, "RUNNING")]),
    ]


def test_a_failure_climbing_the_tree_is_named_once_at_the_deepest_node() -> None:
    events = [
        {"event": "status", "t": 1.0, "node": n, "to": "FAILURE", "reason": "no mug"} for n in ("leaf", "mid", "root")
    ]
    events.append({"event": "exception", "t": 2.0, "error": "ValueError: x"})
    assert failure_lines({"reason": "3 grasp: no mug"}, events) == [
        "run: 3 grasp: no mug",
        "t=1.0 s  leaf: no mug",
        "t=2.0 s  exception: ValueError: x",
    ]


def test_chromium_shows_every_section_and_the_page_is_not_blank(run_dir: Path) -> None:
    url = (run_dir / "report.html").as_uri()
    dom = dump_dom(url)
    for element in (
        'id="outcome"',
        'id="failures"',
        'id="phases"',
        'id="map"',
        'id="tree"',
        'id="timeline"',
        'id="frames"',
    ):
        assert element in dom, element
    assert len(re.findall(r"<tr class=\"row-", dom)) == 3
    assert re.search(r'<div id="map"><img src="data:image/png;base64,', dom)
    assert re.search(r'<div id="tree"><svg', dom)
    assert len(re.findall(r'<rect class="seg ', dom)) >= 6
    assert len(re.findall(r'<figure class="frame"><img src="data:image/png', dom)) >= 4
    image = screenshot(url, run_dir / "screenshot.png")
    assert not_blank(image)
    failure_red = np.array([0xC0, 0x39, 0x2B]) / 255  # the outcome badge is drawn
    assert (np.abs(image[..., :3] - failure_red).max(axis=-1) < 0.05).sum() > 100
