"""`geff run --serve 127.0.0.1:PORT`: a live web page of a running mission.

The page shows the tree with every node's status as it changes (filled by status, the palette of
tree.svg) and the map as it grows (the report's map picture, redrawn every few seconds), plus the
run time, the running step and the run log's latest events. It is one HTML page with a little
JavaScript over Server-Sent Events (`/events`; EventSource reconnects by itself), served by the
standard library's threading HTTP server: no dependency, and SSE is enough for one-way updates.
`/state` is the same state as one JSON object.

Loopback by default (127.0.0.1): the page shows the robot's surroundings, so serving it on other
interfaces is the user's explicit choice (`--serve 0.0.0.0:8765`). The server runs on its own
threads; the tick loop only swaps in new state (the map's layers are gathered on the tick thread,
at most every `map_period_s` of run time, and drawn on the server's renderer thread).
"""

from __future__ import annotations

import base64
import io
import json
import logging
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

from executive.run.watch import RunTexts, RunWatcher

log = logging.getLogger("geff.live")


def tree_nodes(root: Any) -> list[dict[str, Any]]:
    """The tree as a flat pre-order list: id, parent id, depth, name, kind, status."""
    from executive.reports.tree_picture import kind_of

    out: list[dict[str, Any]] = []

    def walk(node: Any, parent: int | None, depth: int) -> None:
        index = len(out)
        out.append(
            {
                "id": index,
                "parent": parent,
                "depth": depth,
                "name": node.name,
                "kind": kind_of(node)[0],
                "status": node.status.name.lower(),
            }
        )
        for child in node.children:
            walk(child, index, depth + 1)

    walk(root, None, 0)
    return out


class LiveState:
    """What the page shows; versioned so each client sends only what changed."""

    def __init__(self) -> None:
        self.cond = threading.Condition()
        self.version = 0
        self.parts: dict[str, tuple[int, Any]] = {}  # name -> (version, JSON-able value)
        self.ended = False

    def set(self, name: str, value: Any) -> None:
        with self.cond:
            if name in self.parts and self.parts[name][1] == value:
                return
            self.version += 1
            self.parts[name] = (self.version, value)
            self.cond.notify_all()

    def since(self, seen: int, timeout: float) -> tuple[int, dict[str, Any]]:
        """Wait (at most `timeout` s) for parts newer than `seen`; (version, {name: value})."""
        with self.cond:
            if self.version <= seen and not self.ended:
                self.cond.wait(timeout)
            return self.version, {k: v for k, (ver, v) in self.parts.items() if ver > seen}

    def snapshot(self) -> dict[str, Any]:
        with self.cond:
            return {k: v for k, (_, v) in self.parts.items()}


class LivePage(RunWatcher):
    """Serves the live page while the run goes on; `url` once started."""

    def __init__(
        self, host: str = "127.0.0.1", port: int = 8765, map_period_s: float = 2.0, linger_s: float = 1.0
    ) -> None:
        self.host, self.port = host, port
        self.map_period_s = map_period_s
        self.linger_s = linger_s  # wall s the server stays up after the run (the final state)
        self.state = LiveState()
        self.url: str | None = None
        self._server: ThreadingHTTPServer | None = None
        self._layers: Any = None
        self._layers_ready = threading.Event()
        self._last_map = -float("inf")
        self._mission: Any = None
        self._session: Any = None
        self._events: list[str] = []
        self._texts = RunTexts()
        self._so_far = _SoFar()  # the path driven and the viewpoint events, for the map while running
        #: Set when a page first opens the event stream (tests pace a run on it).
        self.connected = threading.Event()
        self._closed = threading.Event()
        self._close_lock = threading.Lock()

    # -- RunWatcher ---------------------------------------------------------------------------
    def start(self, mission: Any, tree: Any, session: Any, run_log: Any) -> None:
        self._mission, self._session = mission, session
        self.open()
        self.state.set("mission", {"name": mission.name, "world": mission.world, "steps": mission.step_names()})
        self.state.set("tree", tree_nodes(tree.root))
        listeners = getattr(run_log, "listeners", None)
        if listeners is not None:
            listeners.append(self._texts)
            listeners.append(self._so_far.event)
            listeners.append(self._event)

    def after_tick(self, now: float, tree: Any, session: Any) -> None:
        self._so_far.pose(session)
        self.state.set("tree", tree_nodes(tree.root))
        step = tree.current_step()
        self.state.set("clock", {"t": round(now, 1), "step": step.label if step is not None else None})
        if now - self._last_map >= self.map_period_s and not self._layers_ready.is_set():
            self._last_map = now
            self._gather(now)

    def finish(self, result: Any) -> None:
        deadline = time.monotonic() + 60.0  # bounded: a busy machine draws slowly
        while self._layers_ready.is_set() and time.monotonic() < deadline:
            time.sleep(0.02)  # the renderer is drawing an earlier map
        self._gather(result.elapsed, result)
        while self._layers_ready.is_set() and time.monotonic() < deadline:
            time.sleep(0.02)  # the final map, before the end is announced
        self.state.set(
            "end", {"outcome": result.outcome, "reason": result.reason, "elapsed_s": round(result.elapsed, 1)}
        )
        self._closed.wait(self.linger_s)  # clients get the final state (unless closed first)
        self.close()

    # -- server -------------------------------------------------------------------------------
    def open(self) -> str:
        """Start serving (idempotent); returns the page's URL."""
        if self._server is None:
            self._server = ThreadingHTTPServer((self.host, self.port), _handler(self))
            self._server.daemon_threads = True
            host, port = self._server.server_address[:2]
            self.url = f"http://{host}:{port}/"
            threading.Thread(target=self._server.serve_forever, name="geff-live-http", daemon=True).start()
            threading.Thread(target=self._render_loop, name="geff-live-map", daemon=True).start()
            log.warning("live page: %s", self.url)
        return self.url or ""

    def close(self) -> None:
        self._closed.set()
        with self.state.cond:
            self.state.ended = True
            self.state.cond.notify_all()
        with self._close_lock:  # the run's finish and a caller may close at once
            server, self._server = self._server, None
        if server is not None:
            server.shutdown()
            server.server_close()

    # -- the map ------------------------------------------------------------------------------
    def _gather(self, now: float, result: Any = None) -> None:
        from executive.reports.run_map import gather_layers

        try:
            allow = None if result is not None else self._texts.allow  # after the run: any text
            run = result if result is not None else self._so_far
            self._layers = (now, gather_layers(self._mission, run, self._session, allow=allow))
            self._layers_ready.set()
        except Exception as error:  # the page must never stop the run
            log.warning("live page: map layers: %s: %s", type(error).__name__, error)

    def _render_loop(self) -> None:
        while self._server is not None or self._layers_ready.is_set():
            if not self._layers_ready.wait(0.2):
                continue
            now, layers = self._layers
            try:
                self.state.set("map", {"t": round(now, 1), "png": _png(layers)})
            except Exception as error:
                log.warning("live page: drawing the map: %s: %s", type(error).__name__, error)
            self._layers_ready.clear()

    def _event(self, record: dict[str, Any]) -> None:
        fields = " ".join(f"{k}={v}" for k, v in record.items() if k not in ("seq", "t", "event"))
        self._events = (self._events + [f"{record.get('t', 0):.1f} s {record.get('event')} {fields}"[:300]])[-12:]
        self.state.set("events", list(self._events))


class _SoFar:
    """What a RunResult holds for the map, gathered while the run goes on: `trajectory` (x, y,
    yaw in `map`, one per tick) and the viewpoint `events` of the run log."""

    KINDS = ("frontier", "object_approach", "base_goal")

    def __init__(self) -> None:
        self.trajectory: list[tuple[float, float, float]] = []
        self.events: list[dict[str, Any]] = []

    def pose(self, session: Any) -> None:
        import math

        try:
            T = session.ctx.T_map_base()
        except Exception:  # no pose yet
            return
        self.trajectory.append((float(T[0, 3]), float(T[1, 3]), math.atan2(float(T[1, 0]), float(T[0, 0]))))

    def event(self, record: dict[str, Any]) -> None:
        if record.get("event") in self.KINDS:
            self.events.append(record)


def _png(layers: Any) -> str:
    """The map layers as a base64 PNG (the report's map, smaller)."""
    from executive.reports.run_map import draw_layers

    buffer = io.BytesIO()
    draw_layers(buffer, layers, title="", dpi=80)  # type: ignore[arg-type]
    return base64.b64encode(buffer.getvalue()).decode("ascii")


def _handler(page: LivePage) -> type[BaseHTTPRequestHandler]:
    class Handler(BaseHTTPRequestHandler):
        def log_message(self, format: str, *args: Any) -> None:  # quiet: the run's terminal is for the run
            log.debug("live page: " + format, *args)

        def do_GET(self) -> None:  # noqa: N802 - http.server's name
            if self.path in ("/", "/index.html"):
                self._send(200, "text/html; charset=utf-8", PAGE.encode())
            elif self.path == "/state":
                self._send(200, "application/json", json.dumps(page.state.snapshot()).encode())
            elif self.path == "/events":
                self._stream()
            else:
                self._send(404, "text/plain", b"not found\n")

        def _send(self, code: int, kind: str, body: bytes) -> None:
            self.send_response(code)
            self.send_header("Content-Type", kind)
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            self.wfile.write(body)

        def _stream(self) -> None:
            self.send_response(200)
            self.send_header("Content-Type", "text/event-stream")
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            page.connected.set()
            seen = 0
            try:
                while True:
                    seen, parts = page.state.since(seen, timeout=5.0)
                    for name, value in parts.items():
                        self.wfile.write(f"event: {name}\ndata: {json.dumps(value)}\n\n".encode())
                    if not parts:
                        self.wfile.write(b": keep-alive\n\n")
                    self.wfile.flush()
                    if page.state.ended and not parts:
                        return
            except (BrokenPipeError, ConnectionResetError):
                return

    return Handler


PAGE = """<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>geff: live run</title>
<style>
body{font:14px/1.4 system-ui,sans-serif;margin:1em;color:#222}
#top{display:flex;gap:1.5em;align-items:baseline} h1{font-size:1.3em;margin:.2em 0}
#main{display:flex;gap:1.5em;align-items:flex-start} #tree{min-width:360px}
.node{margin:1px 0;padding:1px 6px;border-radius:4px;border:1px solid #556;white-space:nowrap;display:inline-block}
.row{display:block} .success{background:#58d68d}.failure{background:#ec7063}.running{background:#5dade2}
.invalid{background:#e5e7e9} #map img{max-width:760px;width:100%} #events{font:12px monospace;color:#444}
.badge{padding:.1em .5em;border-radius:.3em;color:#fff;background:#7f8c8d} .badge.success{background:#27ae60}
.badge.failure,.badge.timeout,.badge.exception{background:#c0392b} #history{display:none}
</style></head><body>
<div id="top"><h1 id="title">geff: connecting...</h1><span id="clock"></span><span id="outcome"></span></div>
<div id="main"><div id="tree"></div><div id="map"><p>the map appears after the first seconds</p></div></div>
<h3>Latest events</h3><div id="events"></div><ol id="history"></ol>
<script>
const seen = {};
function el(tag, cls, text){const e=document.createElement(tag); if(cls) e.className=cls; if(text!==undefined) e.textContent=text; return e;}
function drawTree(nodes){
  const box=document.getElementById('tree'); box.replaceChildren();
  for(const n of nodes){
    const row=el('div','row'); row.style.paddingLeft=(n.depth*18)+'px';
    const node=el('span','node '+n.status,(n.kind? n.kind+' ':'')+n.name);
    node.dataset.status=n.status; node.title=n.status; row.appendChild(node); box.appendChild(row);
    const key=n.id+':'+n.name;
    if(seen[key]!==n.status){seen[key]=n.status;
      document.getElementById('history').appendChild(el('li','',n.name+' '+n.status));}
  }
}
const source=new EventSource('/events');
source.addEventListener('mission',e=>{const m=JSON.parse(e.data);
  document.getElementById('title').textContent="mission '"+m.name+"' in "+m.world;});
source.addEventListener('tree',e=>drawTree(JSON.parse(e.data)));
source.addEventListener('clock',e=>{const c=JSON.parse(e.data);
  document.getElementById('clock').textContent=c.t.toFixed(1)+' s'+(c.step? ', '+c.step:'');});
source.addEventListener('map',e=>{const m=JSON.parse(e.data); const img=el('img');
  img.src='data:image/png;base64,'+m.png; img.alt='map at '+m.t+' s'; img.dataset.t=m.t;
  document.getElementById('map').replaceChildren(img);});
source.addEventListener('events',e=>{const box=document.getElementById('events'); box.replaceChildren();
  for(const line of JSON.parse(e.data)) box.appendChild(el('div','',line));});
source.addEventListener('end',e=>{const r=JSON.parse(e.data); const b=el('span','badge '+r.outcome,r.outcome);
  b.id='badge'; document.getElementById('outcome').replaceChildren(b); source.close();});
</script></body></html>
"""
