"""What a run knew and did, as map layers, and the top-down picture of them (report's map.png).

`gather_layers(mission, result, session)` collects, in the `map` frame (x forward/east, y left,
z up, REP 103): the semantic grid's cost with impassable cells and the mission's avoided regions
told apart, the main query's point scores, the base path driven and the last one planned, the
goal, viewpoints the skills chose (exploration frontiers, object-search approach poses, navigation
goals, from the run log), the located clusters and the grasp pose. The picture (`draw_map`),
the rerun recording and report.html use the same layers, so they agree.
"""

from __future__ import annotations

import textwrap
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from executive.missions.model import Mission, step_name

#: Colours of the map's layers, one each (the score heatmap uses matplotlib's `inferno`, so the
#: others stay out of its black-red-yellow range).
COLOURS = {
    "impassable": "#00a5c8",
    "avoided": "#d81b9a",
    "driven": "#1f4fd8",
    "planned": "#2ca02c",
    "goal": "#2ca02c",
    "frontier": "#ff8c00",
    "search_view": "#8c564b",
    "receptacle": "#ff7f0e",
    "object": "#9467bd",
    "part": "#e377c2",
    "grasp": "#000000",
}
SCORE_FLOOR = 0.3  # scores below are not drawn (most points, and not informative)


@dataclass
class Viewpoint:
    """A pose a skill chose to look from or go to: map x, y (m), yaw (rad) or None."""

    kind: str  # frontier | search_view | nav_goal
    x: float
    y: float
    yaw: float | None
    t: float


@dataclass
class MapLayers:
    """Everything drawn on the map; arrays in the `map` frame, m."""

    grid: Any = None  # perception.types.SemanticGrid with the mission's avoid costs
    impassable: np.ndarray | None = None  # H x W bool, cost inf on known cells
    avoided: np.ndarray | None = None  # H x W bool, cost raised by the mission's `avoid` texts
    avoid_texts: list[str] = field(default_factory=list)
    query: str | None = None
    points: np.ndarray | None = None  # (N, 3)
    scores: np.ndarray | None = None  # (N,)
    driven: np.ndarray | None = None  # (T, 3) x, y, yaw
    planned: np.ndarray | None = None  # (K, 2)
    goal: np.ndarray | None = None  # 4x4 T_map_base
    viewpoints: list[Viewpoint] = field(default_factory=list)
    clusters: dict[str, Any] = field(default_factory=dict)  # receptacle/object/part -> Cluster
    grasp: np.ndarray | None = None  # 4x4 T_map_tcp at the grasp

    def extent(self) -> tuple[float, float, float, float] | None:
        """(x0, x1, y0, y1) of the grid, m."""
        if self.grid is None:
            return None
        h, w = self.grid.shape
        g = self.grid
        return g.origin_x, g.origin_x + w * g.resolution, g.origin_y, g.origin_y + h * g.resolution


def main_query(mission: Mission) -> str | None:
    """The text the heatmap shows: the object searched for, else the navigation target."""
    for step in reversed(mission.steps):
        if step_name(step) == "search_object":
            return step.search_object.object
    for step in reversed(mission.steps):
        if step_name(step) == "navigate_to":
            return step.navigate_to.target
    return None


def avoid_texts(mission: Mission) -> list[str]:
    out: list[str] = []
    for step in mission.steps:
        if step_name(step) == "navigate_to":
            out += [a for a in step.navigate_to.avoid if a not in out]
    return out


def blackboard(key_name: str) -> Any:
    """A skills' blackboard value by its `skills.keys` name, or None."""
    import py_trees

    try:
        from skills import keys
    except ImportError:
        return None
    return py_trees.blackboard.Blackboard.storage.get(getattr(keys, key_name))


def viewpoints_from(events: list[dict[str, Any]]) -> list[Viewpoint]:
    """Viewpoints in the run log: `frontier` (explore), `object_approach` (search), `base_goal`."""
    out = []
    kinds = {"frontier": "frontier", "object_approach": "search_view", "base_goal": "nav_goal"}
    for event in events:
        kind = kinds.get(event.get("event", ""))
        goal = event.get("goal")
        if kind is None or not isinstance(goal, (list, tuple)) or len(goal) < 2:
            continue
        yaw = float(goal[2]) if len(goal) > 2 else None
        out.append(Viewpoint(kind, float(goal[0]), float(goal[1]), yaw, float(event.get("t", 0.0))))
    return out


def _perception(session: Any) -> Any:
    perception = getattr(session.ctx, "perception", None)
    return getattr(perception, "inner", perception)


def grid_layers(
    perception: Any, avoid: list[str], avoid_cost: float, allow: Callable[[Any], bool] | None = None
) -> tuple[Any, Any, Any]:
    """(grid with the avoid costs, impassable mask, avoided mask), or Nones; with `allow`, only
    when it accepts the affordance texts (`watch.RunTexts`: texts the run has used)."""
    try:
        from skills.navigate_to import affordance_costs

        # The same costs the navigation planned with, so the picture shows what it avoided.
        costs = affordance_costs(avoid, avoid_cost)
        if allow is not None and not allow(costs):
            return None, None, None
        grid = perception.grid(costs)
        plain = perception.grid(affordance_costs([], avoid_cost)) if avoid else grid
    except Exception:
        return None, None, None
    known = np.asarray(grid.known, bool)
    impassable = np.isinf(grid.cost) & known
    avoided = known & ~impassable & (np.asarray(grid.cost) > np.asarray(plain.cost) + 1e-6)
    return grid, impassable, avoided


def gather_layers(
    mission: Mission,
    result: Any,
    session: Any,
    with_grid: bool = True,
    with_query: bool = True,
    allow: Callable[[Any], bool] | None = None,
) -> MapLayers:
    """The layers of a run (at its end, or now while it runs); the grid and the query are the
    costly ones (a perception call each), left out with `with_grid`/`with_query` False, and while
    the run goes on asked only with texts `allow` accepts (`watch.RunTexts.allow`)."""
    perception = _perception(session)
    layers = MapLayers(avoid_texts=avoid_texts(mission), query=main_query(mission))
    if with_grid:
        cost = getattr(getattr(session.ctx, "config", None), "avoid_cost", 100.0)
        layers.grid, layers.impassable, layers.avoided = grid_layers(perception, layers.avoid_texts, cost, allow)
    if with_query and layers.query is not None and (allow is None or allow([layers.query])):
        try:
            q = perception.query([layers.query])
            layers.points, layers.scores = np.asarray(q.points, float), np.asarray(q.scores, float)
        except Exception:  # a perception that cannot answer now: no heatmap
            pass
    trajectory = np.asarray(getattr(result, "trajectory", []) or [], dtype=float)
    layers.driven = trajectory if trajectory.ndim == 2 and len(trajectory) else None
    planned = blackboard("BASE_PATH")
    if isinstance(planned, np.ndarray) and planned.ndim == 2 and len(planned) > 1:
        layers.planned = planned[:, :2]
    goal = blackboard("BASE_GOAL")
    if isinstance(goal, np.ndarray) and goal.shape == (4, 4):
        layers.goal = goal
    layers.viewpoints = viewpoints_from(list(getattr(result, "events", []) or []))
    for key in ("RECEPTACLE_CLUSTER", "OBJECT_CLUSTER", "PART_CLUSTER"):
        cluster = blackboard(key)
        if cluster is not None and hasattr(cluster, "lower"):
            layers.clusters[key.split("_")[0].lower()] = cluster
    plan = blackboard("GRASP_PLAN")
    T = getattr(plan, "T_map_grasp", None)
    if isinstance(T, np.ndarray) and T.shape == (4, 4):
        layers.grasp = T
    return layers


def draw_map(path: Path, mission: Mission, result: Any, session: Any) -> list[str]:
    """Top-down picture of what the robot knew and did; returns the legend's entries."""
    return draw_layers(path, gather_layers(mission, result, session), title=_title(mission, result))


def _title(mission: Mission, result: Any) -> str:
    status = "succeeded" if result.success else f"failed: {result.reason}"
    return "\n".join(textwrap.wrap(f"{mission.name} in {mission.world}: {status}", 90)[:3])


def _arrow(ax: Any, x: float, y: float, yaw: float, colour: str, length: float = 0.3) -> None:
    ax.arrow(x, y, length * np.cos(yaw), length * np.sin(yaw), width=0.025, color=colour, zorder=6)


AVOIDED_ALPHA = 0.55


def _blend(colour: str, alpha: float) -> tuple[float, float, float]:
    """`colour` at `alpha` over white, as RGB in 0..1 (what the map and its legend both show)."""
    rgb = np.array([int(colour[i : i + 2], 16) / 255 for i in (1, 3, 5)])
    return tuple(float(v) for v in alpha * rgb + (1 - alpha))  # type: ignore[return-value]


def grid_rgba(layers: MapLayers) -> np.ndarray:
    """The grid as an RGBA picture (rows = y): known cells grey by cost (0.85 the cheapest .. 0.25
    the costliest cell that is neither avoided nor impassable), avoided cells and impassable cells in their own colours, unknown
    cells transparent (white)."""
    grid = layers.grid
    h, w = grid.shape
    known = np.asarray(grid.known, bool)
    impassable = layers.impassable if layers.impassable is not None else np.zeros((h, w), bool)
    avoided = layers.avoided if layers.avoided is not None else np.zeros((h, w), bool)
    cost = np.where(np.isfinite(grid.cost), grid.cost, 0.0).astype(float)
    plain = known & ~impassable & ~avoided
    low = float(cost[plain].min()) if plain.any() else 0.0
    span = (float(cost[plain].max()) - low) if plain.any() else 0.0
    grey = 0.85 - 0.6 * np.clip((cost - low) / span, 0.0, 1.0) if span > 0 else np.full((h, w), 0.85)
    out = np.ones((h, w, 4))
    out[..., :3] = grey[..., None]
    out[..., 3] = known.astype(float)
    out[avoided & known, :3] = _blend(COLOURS["avoided"], AVOIDED_ALPHA)
    rgb = np.array([int(COLOURS["impassable"][i : i + 2], 16) / 255 for i in (1, 3, 5)])
    out[impassable, :3] = rgb
    out[impassable, 3] = 1.0
    return out


def draw_layers(path: Path, layers: MapLayers, title: str = "", dpi: int = 110) -> list[str]:
    """Draw `layers` to `path` (PNG, or a binary file object); every colour has a legend entry.
    Returns the entries."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    fig, ax = plt.subplots(figsize=(10, 7))
    handles: list[Any] = []
    extent = layers.extent()
    if extent is not None:
        ax.imshow(grid_rgba(layers), origin="lower", extent=extent, interpolation="nearest", zorder=1)
        handles.append(Patch(fc="#b3b3b3", ec="#777", label="known floor: grey, darker = costlier (white: unknown)"))
        if layers.impassable is not None and layers.impassable.any():
            handles.append(Patch(fc=COLOURS["impassable"], label="impassable (lethal: obstacle, person)"))
        if layers.avoided is not None and layers.avoided.any():
            handles.append(
                Patch(
                    fc=_blend(COLOURS["avoided"], AVOIDED_ALPHA),
                    label=f"avoided: {', '.join(layers.avoid_texts)} (extra cost)",
                )
            )
    if layers.points is not None and len(layers.points):
        keep = layers.scores > SCORE_FLOOR
        if keep.any():
            sc = ax.scatter(
                layers.points[keep, 0],
                layers.points[keep, 1],
                c=layers.scores[keep],
                s=2,
                cmap="inferno",
                vmin=SCORE_FLOOR,
                vmax=1.0,
                zorder=3,
            )
            fig.colorbar(sc, ax=ax, fraction=0.04, pad=0.02, label=f"score of '{layers.query}' (points)")
    if layers.driven is not None and len(layers.driven) > 1:
        handles += ax.plot(
            layers.driven[:, 0],
            layers.driven[:, 1],
            "-",
            color=COLOURS["driven"],
            lw=1.5,
            label="base path (driven)",
            zorder=4,
        )
        handles += ax.plot(*layers.driven[0, :2], "o", color=COLOURS["driven"], label="start", zorder=5)
    if layers.planned is not None:
        handles += ax.plot(
            layers.planned[:, 0],
            layers.planned[:, 1],
            "--",
            color=COLOURS["planned"],
            lw=1.2,
            label="last planned path",
            zorder=4,
        )
    if layers.goal is not None:
        yaw = float(np.arctan2(layers.goal[1, 0], layers.goal[0, 0]))
        _arrow(ax, layers.goal[0, 3], layers.goal[1, 3], yaw, COLOURS["goal"])
        handles += ax.plot(
            layers.goal[0, 3],
            layers.goal[1, 3],
            "*",
            ms=14,
            color=COLOURS["goal"],
            label="goal (arrow: heading)",
            zorder=6,
        )
    handles += _draw_viewpoints(ax, layers.viewpoints)
    for kind, cluster in layers.clusters.items():
        lo, hi = np.asarray(cluster.lower), np.asarray(cluster.upper)
        patch = plt.Rectangle(
            (lo[0], lo[1]),
            hi[0] - lo[0],
            hi[1] - lo[1],
            fill=False,
            ec=COLOURS[kind],
            lw=2,
            label=f"{kind}: {getattr(cluster, 'label', '')}",
            zorder=5,
        )
        ax.add_patch(patch)
        handles.append(patch)
    if layers.grasp is not None:
        approach = float(np.arctan2(layers.grasp[1, 0], layers.grasp[0, 0]))
        _arrow(ax, layers.grasp[0, 3], layers.grasp[1, 3], approach, COLOURS["grasp"], 0.15)
        handles += ax.plot(
            layers.grasp[0, 3],
            layers.grasp[1, 3],
            "X",
            ms=9,
            color=COLOURS["grasp"],
            label="grasp point (arrow: approach)",
            zorder=7,
        )
    ax.set_aspect("equal")
    ax.set_xlabel("x (m, map)")
    ax.set_ylabel("y (m, map)")
    ax.set_title(title, fontsize=8)
    labels = [h.get_label() for h in handles]
    if handles:
        # Below the map (beside it, a colour bar and a legend squeeze the map and read far apart).
        ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=2, fontsize=8, frameon=False)
    fig.savefig(path, dpi=dpi, bbox_inches="tight", format="png")
    plt.close(fig)
    return labels


def _draw_viewpoints(ax: Any, viewpoints: list[Viewpoint]) -> list[Any]:
    handles = []
    styles = {
        "frontier": ("^", COLOURS["frontier"], "exploration viewpoints (frontiers)"),
        "search_view": ("s", COLOURS["search_view"], "object-search viewpoints"),
        "nav_goal": ("P", COLOURS["planned"], "navigation goals"),
    }
    for kind, (marker, colour, label) in styles.items():
        chosen = [v for v in viewpoints if v.kind == kind]
        if not chosen:
            continue
        xs, ys = [v.x for v in chosen], [v.y for v in chosen]
        handles += ax.plot(xs, ys, marker, ls="none", ms=7, mfc="none", mec=colour, mew=1.5, label=label, zorder=6)
        for v in chosen:
            if v.yaw is not None:
                _arrow(ax, v.x, v.y, v.yaw, colour, 0.2)
    return handles
