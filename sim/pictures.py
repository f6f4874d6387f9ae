"""Pictures of worlds: a labelled top-down map, and camera frames (RGB, depth, segmentation).

matplotlib with the Agg backend (no screen needed).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from drivers import b1_model
from drivers.camera import RGBDFrame
from sim.object_library import resolve
from sim.world_spec import WorldSpec

_GROUND = {
    "floor": "#d8d4cc",
    "lawn": "#6fae5a",
    "road": "#77777c",
    "carpet": "#a48fb5",
    "tile": "#ecece6",
    "sidewalk": "#b9b9b2",
    "rug": "#994d40",
    "gravel": "#8c857a",
    "flower bed": "#734d33",
}


def _pyplot():  # type: ignore[no-untyped-def]
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _rect(cx: float, cy: float, length: float, depth: float, yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1], [-1, -1]]) * [length / 2, depth / 2]
    return corners @ np.array([[c, s], [-s, c]]) + [cx, cy]


def top_down(world: WorldSpec, out: str | Path, dpi: int = 110) -> Path:
    """Draw the floor plan, ground regions, receptacles, objects, people and the robot's start."""
    plt = _pyplot()
    (x0, y0), (x1, y1) = world.bounds
    fig, ax = plt.subplots(figsize=(max(5.0, (x1 - x0) * 0.9), max(4.0, (y1 - y0) * 0.9)))
    ax.add_patch(
        plt.Rectangle((x0, y0), x1 - x0, y1 - y0, color=_GROUND["road" if world.outdoor else "floor"], zorder=0)
    )
    for r in world.regions:
        ax.add_patch(
            plt.Rectangle(r.min, r.max[0] - r.min[0], r.max[1] - r.min[1], color=_GROUND[r.label], alpha=0.9, zorder=1)
        )
        ax.text((r.min[0] + r.max[0]) / 2, r.min[1] + 0.1, r.label, fontsize=7, color="#333", ha="center", zorder=2)
    for wall in world.walls:
        (ax_, ay), (bx, by) = wall.start, wall.end
        length = wall.length
        ux, uy = (bx - ax_) / length, (by - ay) / length
        s = 0.0
        for lo, hi in sorted((d.at - d.width / 2, d.at + d.width / 2) for d in wall.doorways) + [(length, length)]:
            if lo > s:
                ax.plot([ax_ + ux * s, ax_ + ux * lo], [ay + uy * s, ay + uy * lo], color="#222", lw=3, zorder=3)
            s = hi
    for r in world.receptacles:
        poly = _rect(r.pose[0], r.pose[1], r.size[0], r.size[1], math.radians(r.pose[2]))
        ax.fill(poly[:, 0], poly[:, 1], color=r.rgba[:3], alpha=0.8, zorder=4)
        ax.text(r.pose[0], r.pose[1], f"{r.label}\n{r.size[2]:.2f} m", fontsize=7, ha="center", va="center", zorder=6)
    for o in world.objects:
        obj = resolve(o, lambda n: (0.3, 0.3, 0.3, 1.0))
        if o.on is not None:
            r = world.receptacle(o.on)
            yaw = math.radians(r.pose[2])
            x = r.pose[0] + math.cos(yaw) * o.at[0] - math.sin(yaw) * o.at[1]
            y = r.pose[1] + math.sin(yaw) * o.at[0] + math.cos(yaw) * o.at[1]
        else:
            assert o.pose is not None
            x, y = o.pose[0], o.pose[1]
        marker = "*" if o.appear_at else "o"
        colour = obj.geoms[0].rgba[:3] if obj.geoms[0].rgba else (0.3, 0.3, 0.3)
        ax.plot(x, y, marker, color=colour, mec="k", ms=6, zorder=7)
        note = f" (t={o.appear_at:g}s)" if o.appear_at else ""
        ax.annotate(obj.label + note, (x, y), xytext=(3, 3), textcoords="offset points", fontsize=6, zorder=8)
    for p in world.people:
        pts = np.array(p.waypoints + ((p.waypoints[0],) if p.loop else ()))
        ax.plot(pts[:, 0], pts[:, 1], "--", color="#c03030", lw=1, zorder=5)
        ax.plot(*pts[0], "s", color="#c03030", zorder=7)
        ax.annotate(
            f"{p.name} (t={p.start_time:g}s)",
            tuple(pts[0]),
            xytext=(3, -9),
            textcoords="offset points",
            fontsize=6,
            color="#c03030",
        )
    rx, ry, ryaw = world.robot_start
    ax.fill(*_rect(rx, ry, *b1_model.BODY_SIZE[:2], math.radians(ryaw)).T, color="#2050c0", alpha=0.6, zorder=6)
    ax.arrow(
        rx,
        ry,
        0.6 * math.cos(math.radians(ryaw)),
        0.6 * math.sin(math.radians(ryaw)),
        width=0.04,
        color="#2050c0",
        zorder=7,
    )
    ax.set_xlim(x0 - 0.3, x1 + 0.3)
    ax.set_ylim(y0 - 0.3, y1 + 0.3)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(
        f"{world.name}: {world.area_m2:.0f} m², {len(world.receptacles)} receptacles, {len(world.objects)} objects",
        fontsize=9,
    )
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    return out


def frame_panels(frame: RGBDFrame, out: str | Path, dpi: int = 110) -> Path:
    """RGB, depth (m) and segmentation side by side, with the segment labels listed."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    axes[0].imshow(frame.rgb)
    axes[0].set_title(f"{frame.camera} RGB, t={frame.stamp:.3f} s", fontsize=9)
    valid = frame.depth[frame.depth > 0]
    im = axes[1].imshow(
        np.where(frame.depth > 0, frame.depth, np.nan),
        cmap="viridis",
        vmin=0,
        vmax=float(valid.max()) if valid.size else 1.0,
    )
    axes[1].set_title("depth (m; blank = no return)", fontsize=9)
    fig.colorbar(im, ax=axes[1], fraction=0.035)
    seg = frame.segmentation
    if seg is not None:
        ids = seg.ids
        present = [int(i) for i in np.unique(ids) if i >= 0]
        rng = np.random.default_rng(0)
        palette = rng.uniform(0.15, 1.0, (max(present, default=0) + 2, 3))
        picture = np.where((ids >= 0)[..., None], palette[np.maximum(ids, 0)], 0.0)
        axes[2].imshow(picture)
        names = sorted({f"{seg.labels[i][0]}/{seg.labels[i][1]}" for i in present})
        axes[2].set_title("segmentation (object/part)", fontsize=9)
        axes[2].text(1.02, 1.0, "\n".join(names[:40]), transform=axes[2].transAxes, fontsize=6, va="top")
    for ax in axes:
        ax.set_xticks([])
        ax.set_yticks([])
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    return out
