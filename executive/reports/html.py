"""report.html: one self-contained page (no network, no scripts) beside report.json.

    write_html(DIR) -> DIR/report.html

Built from the report directory alone (report.json, run.jsonl, tree.svg, map.png, frames/), so
it can be rebuilt for any run: the outcome and failure reasons, the phase table, the map (its
legend in the picture: a colour for each layer), the tree with statuses, a Gantt timeline of
node statuses from the run log, and the head-camera frames at each phase change. Pictures are
embedded as data: URIs, SVG inline.
"""

from __future__ import annotations

import base64
import html
import json
import re
from pathlib import Path
from typing import Any

from executive.run.runlog import read_log

#: Status fills (the tree picture's palette, executive.reports.tree_picture.STATUS_FILL).
FILL = {"SUCCESS": "#58d68d", "FAILURE": "#ec7063", "RUNNING": "#5dade2", "INVALID": "#e5e7e9"}
_STYLE = """
body{font:14px/1.4 system-ui,sans-serif;margin:1.5em auto;max-width:1200px;color:#222;padding:0 1em}
h1{font-size:1.5em;margin-bottom:.2em} h2{font-size:1.15em;margin-top:1.6em;border-bottom:1px solid #ccc}
.badge{display:inline-block;padding:.15em .6em;border-radius:.3em;color:#fff;font-weight:600}
.success{background:#27ae60}.failure,.exception,.timeout{background:#c0392b}.preempted{background:#7f8c8d}
table{border-collapse:collapse} td,th{border:1px solid #ddd;padding:.25em .6em;text-align:left;vertical-align:top}
th{background:#f4f6f7} tr.row-failure td{background:#fdedec} tr.row-success td:nth-child(3){color:#1e8449}
tr.row-not_run td{color:#888}
.frames{display:flex;flex-wrap:wrap;gap:.8em} figure{margin:0;border:1px solid #ddd;padding:.3em;background:#fafafa}
figcaption{font-size:.85em} .legend span{display:inline-block;margin-right:1em}
.legend i{display:inline-block;width:1em;height:1em;vertical-align:middle;margin-right:.3em;border:1px solid #888}
#tree>svg{max-width:100%;height:auto} #tree details{overflow-x:auto} #timeline svg{width:100%;height:auto} #map img{max-width:100%} .muted{color:#777}
"""


def _esc(value: Any) -> str:
    return html.escape("" if value is None else str(value))


def _fmt(value: Any, unit: str = "") -> str:
    if value is None:
        return "–"
    if isinstance(value, float):
        return f"{value:.1f}{unit}"
    return f"{value}{unit}"


def _data_uri(path: Path, mime: str) -> str:
    return f"data:{mime};base64,{base64.b64encode(path.read_bytes()).decode('ascii')}"


def _inline_svg(path: Path) -> str:
    text = path.read_text(encoding="utf-8")
    text = re.sub(r"<\?xml[^>]*>|<!DOCTYPE[^>]*>", "", text)
    return text.strip()


def _header(report: dict[str, Any]) -> str:
    mission = report.get("mission", {})
    outcome = report.get("outcome", "unknown")
    reason = f"<p><b>Why:</b> {_esc(report['reason'])}</p>" if report.get("reason") else ""
    truth = report.get("ground_truth") or {}
    task = (
        f"<p>Ground truth: task {'achieved' if truth.get('task_success') else 'not achieved'}</p>"
        if "task_success" in truth
        else ""
    )
    return (
        f"<h1>Mission '{_esc(mission.get('name'))}' in {_esc(mission.get('world'))}</h1>"
        f"<p><span class='badge {_esc(outcome)}' id='outcome'>{_esc(outcome)}</span> after "
        f"{_fmt(report.get('elapsed_s'), ' s')} run time ({_fmt(report.get('wall_s'), ' s')} wall), "
        f"{_esc(report.get('session'))}</p>{reason}{task}"
    )


def _phases(report: dict[str, Any]) -> str:
    rows = []
    for p in report.get("phases", []):
        rows.append(
            f"<tr class='row-{_esc(p['status'])}'><td>{p['index'] + 1}</td><td>{_esc(p['step'])}</td>"
            f"<td>{_esc(p['status'])}</td><td>{p['attempts']}</td><td>{_fmt(p['started_at'], ' s')}</td>"
            f"<td>{_fmt(p['ended_at'], ' s')}</td><td>{_fmt(p['duration_s'], ' s')}</td>"
            f"<td>{_esc(p['reason'] or '')}</td></tr>"
        )
    return (
        "<h2>Phases</h2><table id='phases'><thead><tr><th>#</th><th>step</th><th>status</th><th>attempts</th>"
        "<th>start</th><th>end</th><th>duration</th><th>reason</th></tr></thead><tbody>"
        + "".join(rows)
        + "</tbody></table>"
    )


def failure_lines(report: dict[str, Any], events: list[dict[str, Any]]) -> list[str]:
    """Why things failed: the run's reason, every node failure with its reason, exceptions,
    driver faults and picture errors, in run order."""
    lines = []
    if report.get("reason"):
        lines.append(f"run: {report['reason']}")
    said: set[tuple[float, str]] = set()  # a failure climbs the tree: name the deepest node once
    for e in events:
        if e.get("event") == "status" and e.get("to") == "FAILURE":
            key = (float(e.get("t", 0.0)), str(e.get("reason")))
            if key in said:
                continue
            said.add(key)
            lines.append(f"t={e.get('t', 0):.1f} s  {e.get('node')}: {e.get('reason') or 'failed'}")
        elif e.get("event") == "exception":
            lines.append(f"t={e.get('t', 0):.1f} s  exception: {e.get('error')}")
        elif e.get("event") == "driver_fault" and e.get("fault"):
            lines.append(f"t={e.get('t', 0):.1f} s  {e.get('device')} fault: {e.get('fault')}")
        elif e.get("event") in ("skill_failure", "guard_failure") and e.get("reason"):
            lines.append(f"t={e.get('t', 0):.1f} s  {e.get('skill', e.get('event'))}: {e.get('reason')}")
    lines += [f"picture: {p}" for p in report.get("picture_errors", [])]
    return lines


def _failures(report: dict[str, Any], events: list[dict[str, Any]]) -> str:
    lines = failure_lines(report, events)
    body = (
        ("<ul>" + "".join(f"<li>{_esc(line)}</li>" for line in lines) + "</ul>")
        if lines
        else "<p class='muted'>Nothing failed.</p>"
    )
    return f"<h2>Failures</h2><div id='failures'>{body}</div>"


def status_segments(events: list[dict[str, Any]], end: float) -> list[tuple[str, list[tuple[float, float, str]]]]:
    """Per node (in order of first activity): (start s, end s, STATUS) segments from the
    run log's `status` events; INVALID (not running, reset) is left out."""
    current: dict[str, tuple[float, str]] = {}
    rows: dict[str, list[tuple[float, float, str]]] = {}
    for e in events:
        if e.get("event") != "status":
            continue
        node, t, to = str(e.get("node")), float(e.get("t", 0.0)), str(e.get("to"))
        if node in current:
            t0, status = current.pop(node)
            if status != "INVALID":
                rows.setdefault(node, []).append((t0, t, status))
        rows.setdefault(node, [])
        current[node] = (t, to)
    for node, (t0, status) in current.items():
        if status != "INVALID":
            rows[node].append((t0, max(end, t0), status))
    return [(node, segs) for node, segs in rows.items() if segs]


def gantt_svg(events: list[dict[str, Any]], end: float, width: int = 1100) -> str:
    """A Gantt chart of node statuses over run time as inline SVG."""
    rows = status_segments(events, end)
    label_w, row_h, top = 260, 16, 24
    span = max(end, 1e-3)
    plot_w = width - label_w - 20
    height = top + row_h * len(rows) + 40
    parts = [
        f"<svg xmlns='http://www.w3.org/2000/svg' width='{width}' height='{height}' "
        f"viewBox='0 0 {width} {height}' font-family='sans-serif' font-size='11'>"
    ]
    ticks = _ticks(span)
    for t in ticks:
        x = label_w + plot_w * t / span
        parts.append(
            f"<line x1='{x:.1f}' y1='{top - 4}' x2='{x:.1f}' y2='{height - 36}' stroke='#ddd'/>"
            f"<text x='{x:.1f}' y='{top - 8}' text-anchor='middle'>{t:g} s</text>"
        )
    for i, (node, segs) in enumerate(rows):
        y = top + i * row_h
        parts.append(f"<text x='{label_w - 6}' y='{y + row_h - 4}' text-anchor='end'>{_esc(node)}</text>")
        for t0, t1, status in segs:
            x0, x1 = label_w + plot_w * t0 / span, label_w + plot_w * t1 / span
            parts.append(
                f"<rect class='seg {status.lower()}' x='{x0:.1f}' y='{y + 2}' width='{max(x1 - x0, 1.5):.1f}' "
                f"height='{row_h - 4}' fill='{FILL.get(status, '#999')}'>"
                f"<title>{_esc(node)}: {status.lower()} {t0:.1f}–{t1:.1f} s</title></rect>"
            )
    y = height - 18
    for j, status in enumerate(("RUNNING", "SUCCESS", "FAILURE")):
        x = label_w + j * 110
        parts.append(
            f"<rect x='{x}' y='{y - 10}' width='12' height='12' fill='{FILL[status]}'/>"
            f"<text x='{x + 16}' y='{y}'>{status.lower()}</text>"
        )
    parts.append(f"<text x='{label_w + 340}' y='{y}'>run time (s, run clock)</text></svg>")
    return "".join(parts)


def _ticks(span: float) -> list[float]:
    for step in (0.5, 1, 2, 5, 10, 20, 30, 60, 120, 300, 600, 1800):
        if span / step <= 12:
            break
    n = int(span // step)
    return [round(i * step, 6) for i in range(n + 1)]


def _frames(directory: Path) -> str:
    index_path = directory / "frames" / "index.json"
    items = json.loads(index_path.read_text(encoding="utf-8")) if index_path.exists() else []
    figures = []
    for item in items:
        if "file" not in item:
            continue
        src = _data_uri(directory / item["file"], "image/png")
        figures.append(
            f"<figure class='frame'><img src='{src}' alt='head camera at {_esc(item['phase'])}'>"
            f"<figcaption>{_esc(item['phase'])}: {_esc(item['status'])}, t={item['t']:.1f} s"
            f"</figcaption></figure>"
        )
    body = "".join(figures) or "<p class='muted'>No head-camera frames were recorded.</p>"
    return f"<h2>Head camera at each phase change</h2><div class='frames' id='frames'>{body}</div>"


def _tree(directory: Path) -> str:
    svg = directory / "tree.svg"
    if svg.exists():  # fitted to the page, and at its own size (a wide tree's labels get small)
        picture = _inline_svg(svg)
        body = f"{picture}<details><summary>the tree at full size</summary>{picture}</details>"
    else:
        body = "<p class='muted'>No tree picture.</p>"
    legend = "".join(
        f"<span><i style='background:{FILL[s]}'></i>{n}</span>"
        for s, n in (
            ("SUCCESS", "success"),
            ("FAILURE", "failure"),
            ("RUNNING", "running"),
            ("INVALID", "not run / stopped"),
        )
    )
    return f"<h2>Tree (final statuses)</h2><p class='legend'>{legend}</p><div id='tree'>{body}</div>"


def _map(directory: Path) -> str:
    png = directory / "map.png"
    if not png.exists():
        return "<h2>Map</h2><p class='muted'>No map picture.</p>"
    return (
        f"<h2>Map</h2><div id='map'><img src='{_data_uri(png, 'image/png')}' alt='top-down map'></div>"
        "<p class='muted'>map frame (x forward, y left, m); the legend beside the map names every colour.</p>"
    )


def render_html(directory: Path) -> str:
    """The page for the report in `directory`."""
    report = json.loads((directory / "report.json").read_text(encoding="utf-8"))
    log_path = directory / "run.jsonl"
    events = read_log(log_path) if log_path.exists() else []
    end = float(report.get("elapsed_s") or max((e.get("t", 0.0) for e in events), default=0.0))
    title = f"geff run: {report.get('mission', {}).get('name', '')}"
    return (
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
        f"<title>{_esc(title)}</title><style>{_STYLE}</style></head><body>"
        + _header(report)
        + _failures(report, events)
        + _phases(report)
        + _map(directory)
        + _tree(directory)
        + f"<h2>Timeline of node statuses</h2><div id='timeline'>{gantt_svg(events, end)}</div>"
        + _frames(directory)
        + "</body></html>\n"
    )


def write_html(directory: Path) -> Path:
    """Write DIR/report.html from the report files in DIR."""
    path = directory / "report.html"
    path.write_text(render_html(directory), encoding="utf-8")
    return path
