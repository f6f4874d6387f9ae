"""`--rerun`: a recording with every stream, read back with rerun's own reader; it does not change
the run; `geff replay` finds it."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import pytest
from executive_fakes import FakeSession, GradientCamera, looking_steps

from executive.cli import main
from executive.missions.loader import parse_mission
from executive.run.runner import RunConfig, run_mission

rr = pytest.importorskip("rerun")
from rerun.chunk import RrdReader  # noqa: E402

from executive.reports.rerun_record import RerunRecorder, entity_name, query_text  # noqa: E402
from executive.run.watch import RunTexts, RunWatcher  # noqa: E402

MISSION = """\
name: rerun-test
steps:
  - navigate_to: {target: table, avoid: lawn}
  - search_object: {object: mug, within: table}
  - grasp:
"""


def _run(tmp_path: Path, watchers: list) -> tuple[object, Path]:  # type: ignore[type-arg]
    session = FakeSession()
    session.ctx.head_camera = GradientCamera()
    out = tmp_path / "run"
    result = run_mission(
        parse_mission(MISSION, "m.yaml"),
        RunConfig(report_dir=out, progress=False, watchers=watchers, write_pictures=False),
        session=session,
        make_step=looking_steps(failing={"grasp": "nothing to grasp"}),
    )
    return result, out


def _read(path: Path) -> dict[str, dict[str, int]]:
    """entity -> component column -> rows, over the whole recording."""
    columns: dict[str, dict[str, int]] = defaultdict(lambda: defaultdict(int))
    for chunk in RrdReader(path).stream():
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            if ":" in name:
                columns[chunk.entity_path][name] += chunk.num_rows
        assert chunk.is_static or "run" in chunk.timeline_names or chunk.entity_path == "/__properties"
    return columns


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, dict[str, int]], object, Path]:
    tmp = tmp_path_factory.mktemp("rerun")
    result, out = _run(tmp, [RerunRecorder(tmp / "run.rrd", map_period_s=0.5)])
    return _read(tmp / "run.rrd"), result, tmp / "run.rrd"


def test_the_recording_has_every_stream(recording) -> None:  # type: ignore[no-untyped-def]
    columns, result, _ = recording
    expect = {
        "/world": "ViewCoordinates:xyz",
        "/world/map/points": "Points3D:colors",
        "/world/map/grid": "Points3D:positions",
        "/world/robot": "Transform3D:translation",
        "/world/robot/arm": "LineStrips3D:strips",
        "/world/robot/arm/tcp": "Transform3D:translation",
        "/world/cameras/head": "Pinhole:image_from_camera",
        "/world/cameras/head/rgb": "EncodedImage:blob",
        "/world/cameras/head/depth": "DepthImage:buffer",
        "/world/paths/driven": "LineStrips3D:strips",
        "/world/paths/planned": "LineStrips3D:strips",
        "/world/goal": "Transform3D:translation",
        "/world/clusters/object": "Boxes3D:half_sizes",
        "/log": "TextLog:text",
        "/tree": "TextDocument:text",
        f"/tree/{entity_name('2 search_object')}": "TextLog:text",
        f"/tree/{entity_name('1 navigate_to')}": "StateChange:state",
        f"/tree/{entity_name('Drive:grasp')}/status": "Scalars:scalars",
    }
    for entity, column in expect.items():
        assert columns.get(entity, {}).get(column, 0) > 0, (entity, column, sorted(columns))


def test_every_log_event_and_status_change_is_in_the_recording(recording) -> None:  # type: ignore[no-untyped-def]
    columns, result, _ = recording
    events = result.events
    # every event of the log, and the recorder's closing line
    assert columns["/log"]["TextLog:text"] == len(events) + 1 - sum(e["event"] == "run_start" for e in events)
    changes = defaultdict(int)
    for e in events:
        if e["event"] == "status":
            changes[entity_name(e["node"])] += 1
    for node, count in changes.items():
        assert columns[f"/tree/{node}/status"]["Scalars:scalars"] == count, node


def test_the_status_scalars_say_how_the_run_went(recording) -> None:  # type: ignore[no-untyped-def]
    _, _, path = recording
    values = []
    for chunk in RrdReader(path).stream():
        if chunk.entity_path == f"/tree/{entity_name('Drive:grasp')}/status":
            values += [float(v[0]) for v in chunk.to_record_batch().column("Scalars:scalars").to_pylist()]
    assert values and values[-1] == 3.0  # failure


def test_recording_does_not_change_the_run_and_raises_nothing(tmp_path: Path, caplog) -> None:  # type: ignore[no-untyped-def]
    plain, out_plain = _run(tmp_path / "a", [])
    recorded, out_recorded = _run(tmp_path / "b", [RerunRecorder(tmp_path / "x.rrd")])
    assert (out_plain / "run.jsonl").read_bytes() == (out_recorded / "run.jsonl").read_bytes()
    assert not [r for r in caplog.records if r.name == "geff.watch"], caplog.text


class SpyPerception:
    """The fake perception, noting each query/grid call and whether the run had ended."""

    def __init__(self, inner) -> None:  # type: ignore[no-untyped-def]
        self.inner, self.calls, self.ended = inner, [], False

    def query(self, *args, **kwargs):  # type: ignore[no-untyped-def]
        self.calls.append(("query", self.ended))
        return self.inner.query(*args, **kwargs)

    def grid(self, *args, **kwargs):  # type: ignore[no-untyped-def]
        self.calls.append(("grid", self.ended))
        return self.inner.grid(*args, **kwargs)

    def __getattr__(self, name):  # type: ignore[no-untyped-def]
        return getattr(self.inner, name)


class MarkEnd(RunWatcher):
    def __init__(self, spy: SpyPerception) -> None:
        self.spy = spy

    def finish(self, result) -> None:  # type: ignore[no-untyped-def]
        self.spy.ended = True


def test_the_recorder_asks_perception_only_with_texts_the_run_has_used(tmp_path: Path) -> None:
    from executive_fakes import DriveSteps

    session = FakeSession()
    spy = SpyPerception(session.ctx.perception)
    session.ctx.perception = spy
    session.ctx.head_camera = GradientCamera()
    run_mission(
        parse_mission(MISSION, "m.yaml"),
        RunConfig(progress=False, watchers=[MarkEnd(spy), RerunRecorder(tmp_path / "x.rrd", map_period_s=0.1)]),
        session=session,
        make_step=DriveSteps(distance=0.5),
    )  # steps that never call perception
    assert spy.calls and all(ended for _, ended in spy.calls), spy.calls  # only the closing map


def test_run_texts_collects_every_text_of_the_runs_perception_calls() -> None:
    texts = RunTexts()
    for record in [
        {"event": "perception", "call": "locate", "text": "mug", "negatives": ["cup"]},
        {"event": "perception", "call": "query", "positives": ["table"], "negatives": []},
        {"event": "perception", "call": "query_part", "part": "handle"},
        {"event": "perception", "call": "grid", "affordances": {"lawn": 100.0, "person": "inf"}},
        {"event": "status", "text": "not perception"},
    ]:
        texts(record)
    assert texts.texts == {"mug", "cup", "table", "handle", "lawn", "person"}
    assert texts.allow(["mug", "lawn"]) and not texts.allow(["mug", "sofa"])


def test_the_query_follows_the_running_step() -> None:
    mission = parse_mission(MISSION.replace("  - grasp:\n", "  - part_query: {part: handle}\n  - grasp:\n"), "m.yaml")
    assert [query_text(mission, i) for i in range(4)] == ["table", "mug", "handle", "mug"]


def test_geff_run_rerun_writes_into_the_report_directory_by_default(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    import executive.run.runner as runner

    seen = {}

    def fake_run(mission, config):  # type: ignore[no-untyped-def]
        seen["watchers"] = config.watchers
        raise runner.RunError("stop here")

    monkeypatch.setattr(runner, "run_mission", fake_run)
    mission = tmp_path / "m.yaml"
    mission.write_text(MISSION)
    assert main(["run", str(mission), "--report", str(tmp_path / "r"), "--rerun", "-q"]) == 3
    (recorder,) = seen["watchers"]
    assert recorder.path == tmp_path / "r" / "run.rrd"
    assert main(["run", str(mission), "--rerun", str(tmp_path / "x.rrd"), "-q"]) == 3
    assert seen["watchers"][0].path == tmp_path / "x.rrd"


def test_replay_opens_the_runs_recording_or_says_how_to_make_one(tmp_path: Path, monkeypatch, capsys) -> None:  # type: ignore[no-untyped-def]
    import executive.cli.view as cli_view

    assert main(["replay", str(tmp_path)]) == 2
    assert "--rerun" in capsys.readouterr().err
    (tmp_path / "run.rrd").write_bytes(b"")
    calls = []
    monkeypatch.setattr(cli_view.subprocess, "call", lambda cmd: calls.append(cmd) or 0)
    assert main(["replay", str(tmp_path), "--web"]) == 0
    assert calls[0][-3:] == ["rerun", "--web-viewer", str(tmp_path / "run.rrd")]
