"""Draw a py_trees tree as SVG with matplotlib, for machines without graphviz's `dot` binary.

Why drawn here: pydot only writes dot text; turning it into SVG needs graphviz, which is not a
Python package. A behaviour tree is a tree, so a tidy layered layout is a few lines: leaves get
consecutive columns, a parent sits centred over its children, depth gives the row.
"""

from __future__ import annotations

import py_trees
from py_trees.common import Status

_SHAPES = {
    py_trees.composites.Sequence: ("#f5b041", "→"),
    py_trees.composites.Selector: ("#5dade2", "?"),
    py_trees.composites.Parallel: ("#af7ac5", "⇉"),
}
_STATUS_EDGE = {Status.SUCCESS: "#27ae60", Status.FAILURE: "#c0392b", Status.RUNNING: "#2e86c1",
                Status.INVALID: "#555555"}


def _style(node: py_trees.behaviour.Behaviour) -> tuple[str, str]:
    for kind, style in _SHAPES.items():
        if isinstance(node, kind):
            return style
    if isinstance(node, py_trees.decorators.Decorator):
        return "#d5dbdb", "◇"
    if isinstance(node, py_trees.composites.Composite):
        return "#f9e79f", "⊕"
    return "#abebc6", ""


def layout(root: py_trees.behaviour.Behaviour) -> dict[int, tuple[float, int]]:
    """id(node) -> (column, depth)."""
    positions: dict[int, tuple[float, int]] = {}
    next_leaf = [0.0]

    def place(node: py_trees.behaviour.Behaviour, depth: int) -> float:
        children = list(node.children)
        if not children:
            x = next_leaf[0]
            next_leaf[0] += 1.0
        else:
            xs = [place(child, depth + 1) for child in children]
            x = (xs[0] + xs[-1]) / 2.0
        positions[id(node)] = (x, depth)
        return x

    place(root, 0)
    return positions


def draw_tree_svg(root: py_trees.behaviour.Behaviour, path: str, show_status: bool = True) -> None:
    """Write the tree to `path` (SVG; any matplotlib format by suffix)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    positions = layout(root)
    columns = max(x for x, _ in positions.values()) + 1
    rows = max(d for _, d in positions.values()) + 1
    fig, ax = plt.subplots(figsize=(max(4.0, 1.9 * columns), max(2.0, 1.0 * rows + 0.5)))
    ax.set_xlim(-0.6, columns - 0.4)
    ax.set_ylim(-rows + 0.4, 0.6)
    ax.axis("off")
    for node in root.iterate():
        x, depth = positions[id(node)]
        for child in node.children:
            cx, cdepth = positions[id(child)]
            ax.plot([x, cx], [-depth - 0.18, -cdepth + 0.18], color="#7f8c8d", lw=0.8, zorder=1)
    for node in root.iterate():
        x, depth = positions[id(node)]
        colour, symbol = _style(node)
        edge = _STATUS_EDGE.get(node.status, "#555555") if show_status else "#555555"
        label = f"{symbol} {node.name}" if symbol else node.name
        if len(label) > 28:
            label = label[:27] + "…"
        ax.text(x, -depth, label, ha="center", va="center", fontsize=7, zorder=2,
                bbox={"boxstyle": "round,pad=0.3", "fc": colour, "ec": edge, "lw": 1.2})
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
