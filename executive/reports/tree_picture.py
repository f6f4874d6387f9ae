"""Pictures of a py_trees tree: graphviz dot text, and SVG drawn with matplotlib.

Both show each node's status as its fill colour (green success, red failure, blue running,
grey not run), the node's kind by shape/symbol (→ sequence, ? selector, ⇉ parallel, ◇ decorator)
and the full name (long names wrap over lines, never cut).

Why our own dot writer: py_trees' `dot_tree` uses node names as graphviz ids unquoted when they
look like identifiers, so `explore:LookLeft` reads as node `explore` port `LookLeft` and two
recoveries merge into one node. Here every node gets its own id (`n0`, `n1`, ...) and the name is
only a quoted label. Why matplotlib for SVG: pydot writes dot text only; turning it into SVG needs
graphviz's `dot` binary, which is not a Python package. A behaviour tree is a tree, so a layered
layout is short: leaves get consecutive columns, a parent sits centred over its children.
"""

from __future__ import annotations

import shutil
import subprocess
import textwrap

import py_trees
from py_trees.common import Status

#: Status -> (fill colour, text for a legend). One palette for dot, SVG and report.html.
STATUS_FILL = {
    Status.SUCCESS: ("#58d68d", "success"),
    Status.FAILURE: ("#ec7063", "failure"),
    Status.RUNNING: ("#5dade2", "running"),
    Status.INVALID: ("#e5e7e9", "not run / stopped"),
}
_KIND = (
    (py_trees.composites.Sequence, "→", "box"),
    (py_trees.composites.Selector, "?", "octagon"),
    (py_trees.composites.Parallel, "⇉", "parallelogram"),
)
WRAP = 22  # characters per label line


def kind_of(node: py_trees.behaviour.Behaviour) -> tuple[str, str]:
    """(symbol, graphviz shape) of a node's kind."""
    for cls, symbol, shape in _KIND:
        if isinstance(node, cls):
            return symbol, shape
    if isinstance(node, py_trees.decorators.Decorator):
        return "◇", "diamond"
    if isinstance(node, py_trees.composites.Composite):
        return "⊕", "box"
    return "", "ellipse"


def label_of(node: py_trees.behaviour.Behaviour, width: int = WRAP) -> str:
    """The node's kind symbol and full name, wrapped over lines (never truncated)."""
    symbol, _ = kind_of(node)
    text = f"{symbol} {node.name}" if symbol else node.name
    return "\n".join(textwrap.wrap(text, width, break_long_words=True, break_on_hyphens=False)) or text


def _quote(text: str) -> str:
    """A graphviz double-quoted string (ID or label)."""
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'


def tree_to_dot(root: py_trees.behaviour.Behaviour, show_status: bool = True) -> str:
    """Graphviz dot text: one node per behaviour (ids n0.., quoted labels), filled by status."""
    ids: dict[int, str] = {}
    lines = ["digraph tree {", "  ordering=out;", '  node [fontname="Helvetica", fontsize=10, style=filled];']
    for node in _preorder(root):
        ids[id(node)] = f"n{len(ids)}"
        _, shape = kind_of(node)
        fill = STATUS_FILL[node.status][0] if show_status else "#ffffff"
        status = f", tooltip={_quote(STATUS_FILL[node.status][1])}" if show_status else ""
        lines.append(
            f"  {ids[id(node)]} [label={_quote(label_of(node, 40))}, shape={shape}, fillcolor={_quote(fill)}{status}];"
        )
    for node in _preorder(root):
        for child in node.children:
            lines.append(f"  {ids[id(node)]} -> {ids[id(child)]};")
    lines.append("}")
    return "\n".join(lines) + "\n"


def _preorder(root: py_trees.behaviour.Behaviour) -> list[py_trees.behaviour.Behaviour]:
    out = [root]
    for child in root.children:
        out += _preorder(child)
    return out


def dot_to_svg(dot_text: str) -> bytes | None:
    """SVG from graphviz's `dot` binary, or None when it is not installed (or fails)."""
    binary = shutil.which("dot")
    if binary is None:
        return None
    try:
        done = subprocess.run([binary, "-Tsvg"], input=dot_text.encode(), capture_output=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return done.stdout if done.returncode == 0 and done.stdout else None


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
    """Write the tree to `path` (SVG; any matplotlib format by suffix), nodes filled by status."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    plt.rcParams["svg.fonttype"] = "none"  # labels stay text: searchable, selectable, smaller
    positions = layout(root)
    columns = max(x for x, _ in positions.values()) + 1
    rows = max(d for _, d in positions.values()) + 1
    row_height = 1.3  # room for three wrapped label lines
    fig, ax = plt.subplots(figsize=(max(5.0, 1.6 * columns), max(2.5, 0.8 * rows * row_height + 1.0)))
    ax.set_xlim(-0.6, columns - 0.4)
    ax.set_ylim(-(rows - 1) * row_height - 0.8, 0.6)
    ax.axis("off")
    for node in root.iterate():
        x, depth = positions[id(node)]
        for child in node.children:
            cx, cdepth = positions[id(child)]
            ax.plot(
                [x, cx], [-depth * row_height - 0.25, -cdepth * row_height + 0.25], color="#7f8c8d", lw=0.8, zorder=1
            )
    for node in root.iterate():
        x, depth = positions[id(node)]
        fill = STATUS_FILL[node.status][0] if show_status else "#ffffff"
        ax.text(
            x,
            -depth * row_height,
            label_of(node),
            ha="center",
            va="center",
            fontsize=8,
            zorder=2,
            bbox={"boxstyle": "round,pad=0.35", "fc": fill, "ec": "#34495e", "lw": 0.8},
        )
    if show_status:
        handles = [Patch(fc=fill, ec="#34495e", label=text) for fill, text in STATUS_FILL.values()]
        handles += [Patch(fc="white", ec="white", label="→ sequence  ? selector  ⇉ parallel  ◇ decorator")]
        ax.legend(handles=handles, loc="lower left", fontsize=7, ncol=5, frameon=False, bbox_to_anchor=(0, -0.02))
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
