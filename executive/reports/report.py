"""The run report: report.json, the tree as dot + SVG, and a map picture.

DIR/report.json   success per phase, timings, why it failed, ground truth (simulation)
DIR/run.jsonl     the run log (written during the run, executive.run.runlog)
DIR/tree.dot/.svg the mission's tree, nodes filled by their final status
DIR/map.png       semantic grid (cost), base path driven and planned, goal, clusters,
                  and a heatmap of the main query's scores
DIR/frames/       the head camera at each phase change (executive.reports.phase_frames)
DIR/report.html   all of it on one self-contained page (executive.reports.html)
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from executive.missions.model import Mission, step_name
from executive.run.runlog import _jsonable
from executive.run.tree import MissionTree, write_tree_pictures


def _phase_dict(phase: Any) -> dict[str, Any]:
    return {
        "index": phase.index,
        "step": phase.step,
        "status": phase.status,
        "attempts": phase.attempts,
        "started_at": phase.started_at,
        "ended_at": phase.ended_at,
        "duration_s": phase.duration,
        "reason": phase.reason,
    }


def build_report(mission: Mission, result: Any, session: Any) -> dict[str, Any]:
    """The report as a JSON-able dict."""
    perception = getattr(session.ctx, "perception", None)
    calls = dict(getattr(perception, "calls", {}) or {})
    phases = [_phase_dict(p) for p in result.phases]
    return _jsonable(
        {
            "mission": {
                "name": mission.name,
                "world": mission.world,
                "seed": mission.seed,
                "task": mission.task,
                "steps": [
                    {step_name(s): getattr(s, step_name(s)).model_dump(mode="json", exclude_none=True)}
                    for s in mission.steps
                ],
            },
            "session": session.description,
            "success": result.success,
            "outcome": result.outcome,
            "reason": result.reason,
            "elapsed_s": result.elapsed,
            "wall_s": result.wall_s,
            "real_time_factor": (result.elapsed / result.wall_s) if result.wall_s > 0 else None,
            "ticks": result.ticks,
            "phases": phases,
            "phase_success": {f"{p['index'] + 1}_{p['step']}": p["status"] == "success" for p in phases},
            "failed_phase": next((f"{p['index'] + 1} {p['step']}" for p in phases if p["status"] == "failure"), None),
            "ground_truth": result.ground_truth,
            "safe_stop": result.safe_stop,
            "perception_calls": calls,
            "events": len(result.events),
        }
    )


def write_report(
    directory: Path, mission: Mission, result: Any, tree: MissionTree, session: Any, pictures: bool = True
) -> Path:
    """Write the report files into `directory`; returns the report.json path."""
    directory.mkdir(parents=True, exist_ok=True)
    report = build_report(mission, result, session)
    files: dict[str, str] = {"log": "run.jsonl"}
    if pictures:
        try:
            dot_path, svg_path = write_tree_pictures(tree.root, str(directory / "tree"))
            files["tree_dot"], files["tree_svg"] = Path(dot_path).name, Path(svg_path).name
        except Exception as error:  # a picture must never lose the report
            report["picture_errors"] = report.get("picture_errors", []) + [f"tree: {type(error).__name__}: {error}"]
        try:
            draw_map(directory / "map.png", mission, result, session)
            files["map"] = "map.png"
        except Exception as error:
            report["picture_errors"] = report.get("picture_errors", []) + [f"map: {type(error).__name__}: {error}"]
    report["files"] = files
    path = directory / "report.json"
    path.write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    if pictures:
        try:
            from executive.reports.html import write_html

            write_html(directory)
            files["html"] = "report.html"
        except Exception as error:  # the page must never lose the report
            report["picture_errors"] = report.get("picture_errors", []) + [f"html: {type(error).__name__}: {error}"]
        path.write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    return path


def draw_map(path: Path, mission: Mission, result: Any, session: Any) -> list[str]:
    """The map picture (executive.reports.run_map); returns its legend's entries."""
    from executive.reports.run_map import draw_map as draw

    return draw(path, mission, result, session)
