"""`geff run --serve`: the live page, against a short simulated run (the fake robot, paced to wall
time), read over HTTP and shown in headless Chromium while the run goes on."""

from __future__ import annotations

import json
import re
import threading
import time
import urllib.request
from pathlib import Path
from typing import Any

import pytest
from browser import dump_dom, not_blank, screenshot
from executive_fakes import FakeSession, GradientCamera, looking_steps

from executive.cli.view import parse_endpoint
from executive.missions.loader import parse_mission
from executive.reports.live_page import LivePage
from executive.run.runner import RunConfig, run_mission

MISSION = "name: live\nsteps:\n  - navigate_to: {target: table}\n  - search_object: {object: mug}\n  - grasp:\n"


def _start_run(page: LivePage, pace_s: float, wait_for_page: bool = False) -> tuple[threading.Thread, dict[str, Any]]:
    """The fake mission (about 40 ticks) on a thread, `pace_s` wall seconds per tick; with
    `wait_for_page`, the first tick waits until a page has opened the event stream."""
    out: dict[str, Any] = {}

    def pace(tick: int, session: Any) -> None:
        if wait_for_page and tick == 1:
            assert page.connected.wait(60), "no page connected"
        time.sleep(pace_s)

    def run() -> None:
        session = FakeSession()
        session.ctx.head_camera = GradientCamera()
        out["result"] = run_mission(
            parse_mission(MISSION, "m.yaml"),
            RunConfig(progress=False, watchers=[page]),
            session=session,
            make_step=looking_steps(failing={"grasp": "nothing to grasp"}),
            on_tick=pace,
        )

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread, out


def _get(url: str) -> bytes:
    with urllib.request.urlopen(url, timeout=10) as reply:
        return reply.read()


def test_the_page_state_and_event_stream_follow_the_run() -> None:
    page = LivePage("127.0.0.1", 0, map_period_s=0.5, linger_s=2.0)
    url = page.open()
    assert url.startswith("http://127.0.0.1:")
    thread, out = _start_run(page, 0.02)
    names: list[str] = []
    with urllib.request.urlopen(url + "events", timeout=10) as stream:
        for raw in stream:
            line = raw.decode().strip()
            if line.startswith("event: "):
                names.append(line[7:])
            if line.startswith("data: ") and names[-1] == "end":
                assert json.loads(line[6:])["outcome"] == "failure"
                break
    thread.join(10)
    assert {"mission", "tree", "clock", "map", "events", "end"} <= set(names)
    assert names.count("tree") > 5  # statuses as they change, not once
    assert out["result"].outcome == "failure"


def test_loopback_is_the_default_and_endpoints_are_checked() -> None:
    assert parse_endpoint("127.0.0.1:8765") == ("127.0.0.1", 8765)
    assert parse_endpoint("9000") == ("127.0.0.1", 9000)
    assert parse_endpoint(":9000") == ("127.0.0.1", 9000)
    for bad in ("host:port", "1.2.3.4:70000"):
        with pytest.raises(ValueError, match="--serve"):
            parse_endpoint(bad)
    from executive.cli import build_parser

    args = build_parser().parse_args(["run", "m.yaml", "--serve"])
    assert args.serve == "127.0.0.1:8765"


def test_chromium_shows_the_tree_changing_and_the_map_while_the_run_goes_on(tmp_path: Path) -> None:
    page = LivePage("127.0.0.1", 0, map_period_s=0.5, linger_s=15.0)
    url = page.open()
    thread, out = _start_run(page, 0.05, wait_for_page=True)  # about 2 s of wall time once the page is there
    # 20 s of virtual time at most: once the page has closed its event stream (the run ended) it
    # runs out at once
    dom = dump_dom(url, wait_ms=20000)
    history = re.findall(r"<li>([^<]*)</li>", dom)
    for seen in ("1 navigate_to running", "1 navigate_to success", "2 search_object running", "3 grasp failure"):
        assert seen in history, (seen, history)
    assert re.search(r'<div id="map"><img src="data:image/png;base64,', dom)
    assert re.search(r'class="node (success|failure|running|invalid)"', dom)
    assert 'id="badge"' in dom
    deadline = time.monotonic() + 60
    while "end" not in page.state.snapshot() and time.monotonic() < deadline:
        time.sleep(0.1)
    image = screenshot(url, tmp_path / "live.png", size=(1200, 900), wait_ms=1500)  # the final state, lingering
    assert not_blank(image)
    page.close()
    thread.join(30)
    assert out["result"].outcome == "failure"
