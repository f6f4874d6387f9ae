"""The run report: report.json, the tree as dot + SVG, and a map picture.

    DIR/report.json   success per phase, timings, why it failed, ground truth (simulation)
    DIR/run.jsonl     the run log (written during the run, executive.runlog)
    DIR/tree.dot/.svg the mission's tree, nodes outlined by their final status
    DIR/map.png       semantic grid (cost), base path driven and planned, goal, clusters,
                      and a heatmap of the main query's scores
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from executive.mission import Mission, step_name
from executive.runlog import _jsonable
from executive.tree import MissionTree, write_tree_pictures


def _phase_dict(phase: Any) -> dict[str, Any]:
    return {"index": phase.index, "step": phase.step, "status": phase.status, "attempts": phase.attempts,
            "started_at": phase.started_at, "ended_at": phase.ended_at, "duration_s": phase.duration,
            "reason": phase.reason}


def build_report(mission: Mission, result: Any, session: Any) -> dict[str, Any]:
    """The report as a JSON-able dict."""
    perception = getattr(session.ctx, "perception", None)
    calls = dict(getattr(perception, "calls", {}) or {})
    phases = [_phase_dict(p) for p in result.phases]
    return _jsonable({
        "mission": {"name": mission.name, "world": mission.world, "seed": mission.seed, "task": mission.task,
                    "steps": [{step_name(s): getattr(s, step_name(s)).model_dump(mode="json", exclude_none=True)}
                              for s in mission.steps]},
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
    })


def write_report(directory: Path, mission: Mission, result: Any, tree: MissionTree, session: Any,
                 pictures: bool = True) -> Path:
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
    return path


def _main_query(mission: Mission) -> str | None:
    """The text the map's heatmap shows: the object searched for, else the navigation target."""
    for step in reversed(mission.steps):
        name = step_name(step)
        if name == "search_object":
            return step.search_object.object
    for step in reversed(mission.steps):
        if step_name(step) == "navigate_to":
            return step.navigate_to.target
    return None


def _avoid_texts(mission: Mission) -> list[str]:
    out: list[str] = []
    for step in mission.steps:
        if step_name(step) == "navigate_to":
            out += [a for a in step.navigate_to.avoid if a not in out]
    return out


def _blackboard(key_name: str) -> Any:
    import py_trees

    try:
        from skills import keys
    except ImportError:
        return None
    key = getattr(keys, key_name)
    storage = py_trees.blackboard.Blackboard.storage
    return storage.get(key)


def draw_map(path: Path, mission: Mission, result: Any, session: Any) -> None:
    """Top-down picture of what the robot knew and did."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    perception = getattr(session.ctx.perception, "inner", session.ctx.perception)
    fig, ax = plt.subplots(figsize=(8, 7))
    grid = None
    try:
        from skills.navigate_to import affordance_costs

        # The same costs the navigation planned with, so the picture shows what it avoided.
        grid = perception.grid(affordance_costs(_avoid_texts(mission), session.ctx.config.avoid_cost))
    except Exception:
        grid = None
    if grid is not None:
        h, w = grid.shape
        extent = (grid.origin_x, grid.origin_x + w * grid.resolution, grid.origin_y, grid.origin_y + h * grid.resolution)
        cost = np.where(np.isinf(grid.cost), np.nan, grid.cost).astype(float)
        shown = np.where(grid.known, cost, np.nan)
        ax.imshow(shown, origin="lower", extent=extent, cmap="Greys", alpha=0.6, interpolation="nearest")
        lethal = np.where(np.isinf(grid.cost) & grid.known, 1.0, np.nan)
        ax.imshow(lethal, origin="lower", extent=extent, cmap="Reds", vmin=0, vmax=1.5, alpha=0.8,
                  interpolation="nearest")
    text = _main_query(mission)
    if text is not None:
        try:
            q = perception.query([text])
            pts, scores = np.asarray(q.points), np.asarray(q.scores)
            if len(pts):
                keep = scores > 0.3
                sc = ax.scatter(pts[keep, 0], pts[keep, 1], c=scores[keep], s=2, cmap="inferno", vmin=0.3, vmax=1.0)
                fig.colorbar(sc, ax=ax, shrink=0.7, label=f"score of '{text}'")
        except Exception:
            pass
    trajectory = np.asarray(getattr(result, "trajectory", []) or [], dtype=float)
    if trajectory.ndim == 2 and len(trajectory) > 1:
        ax.plot(trajectory[:, 0], trajectory[:, 1], "-", color="tab:blue", lw=1.5, label="base path (driven)")
        ax.plot(*trajectory[0, :2], "o", color="tab:blue", label="start")
    planned = _blackboard("BASE_PATH")
    if isinstance(planned, np.ndarray) and planned.ndim == 2 and len(planned) > 1:
        ax.plot(planned[:, 0], planned[:, 1], "--", color="tab:green", lw=1.2, label="last planned path")
    goal = _blackboard("BASE_GOAL")
    if isinstance(goal, np.ndarray) and goal.shape == (4, 4):
        yaw = float(np.arctan2(goal[1, 0], goal[0, 0]))
        ax.arrow(goal[0, 3], goal[1, 3], 0.3 * np.cos(yaw), 0.3 * np.sin(yaw), width=0.03, color="tab:green")
        ax.plot(goal[0, 3], goal[1, 3], "*", ms=14, color="tab:green", label="goal")
    for key, colour in (("RECEPTACLE_CLUSTER", "tab:orange"), ("OBJECT_CLUSTER", "tab:purple"),
                        ("PART_CLUSTER", "tab:red")):
        cluster = _blackboard(key)
        if cluster is not None and hasattr(cluster, "lower"):
            lo, hi = np.asarray(cluster.lower), np.asarray(cluster.upper)
            ax.add_patch(plt.Rectangle((lo[0], lo[1]), hi[0] - lo[0], hi[1] - lo[1], fill=False, ec=colour, lw=2,
                                       label=f"{key.split('_')[0].lower()}: {getattr(cluster, 'label', '')}"))
    ax.set_aspect("equal")
    ax.set_xlabel("x (m, map)")
    ax.set_ylabel("y (m, map)")
    status = "succeeded" if result.success else f"failed: {result.reason}"
    import textwrap

    ax.set_title("\n".join(textwrap.wrap(f"{mission.name} in {mission.world}: {status}", 90)[:3]), fontsize=8)
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        ax.legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
