"""`geff perception serve`: the perception service over Zenoh for one or more robots."""

from __future__ import annotations

import argparse
import signal
import sys
import threading


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("serve", help="serve the perception service over Zenoh (one map per robot name)")
    p.add_argument("--listen", default="tcp/127.0.0.1:7447", help="Zenoh endpoint (default tcp/127.0.0.1:7447)")
    p.add_argument(
        "--config", metavar="FILE.yaml", help="perception configuration (a `perception:` mapping or the mapping itself)"
    )
    p.add_argument("--backend", choices=("projection", "geff"), help="map backend (overrides the config)")
    p.add_argument(
        "--access",
        metavar="ACCESS.yaml",
        help="access control: users_file, writers (robot -> identities), readers (docs/perception.md)",
    )
    p.add_argument("--max-robots", type=int, default=8, help="maps held at once (default 8); idle ones are evicted")
    p.add_argument(
        "--idle-evict", type=float, default=600.0, help="seconds before an idle robot's map may go (default 600)"
    )
    p.add_argument("--queue", type=int, default=8, help="requests waiting at most; more are answered busy (default 8)")
    p.add_argument("--max-request-mb", type=float, default=16.0, help="largest request, MB (default 16)")
    p.set_defaults(func=_serve)


def _limits(args: argparse.Namespace):  # type: ignore[no-untyped-def]
    """ServerLimits from the flags; SystemExit naming a flag out of range."""
    import math

    from perception.remote import ServerLimits

    checks = (
        ("--max-robots", args.max_robots, 1, 1000),
        ("--idle-evict", args.idle_evict, 1.0, 86_400.0),
        ("--queue", args.queue, 1, 1000),
        ("--max-request-mb", args.max_request_mb, 0.1, 1024.0),
    )
    for flag, value, lo, hi in checks:
        if not (math.isfinite(value) and lo <= value <= hi):
            raise SystemExit(f"geff perception serve: {flag} {value} must be in [{lo}, {hi}]")
    return ServerLimits(
        max_request_bytes=int(args.max_request_mb * 1024 * 1024),
        max_robots=args.max_robots,
        idle_evict_s=args.idle_evict,
        queue_size=args.queue,
    )


def _load_config(path: str | None, section: str = "perception") -> dict:
    """The `section:` mapping of a YAML file (or the whole mapping), read like a mission file:
    regular files only, bounded, no deep nesting or alias bombs. SystemExit with file:line."""
    if not path:
        return {}
    from executive.missions.safe_yaml import YamlInputError, load_located, read_regular_file

    try:
        data = load_located(read_regular_file(path)).data
    except YamlInputError as exc:
        raise SystemExit(f"{path}:{exc.line or 1}: {exc.message}")
    if not isinstance(data, dict):
        raise SystemExit(f"{path}:1: expected a mapping")
    inner = data.get(section, data)
    if not isinstance(inner, dict):
        raise SystemExit(f"{path}:1: {section}: expected a mapping")
    return dict(inner)


def _serve(args: argparse.Namespace) -> int:
    from perception.config import parse_config
    from perception.remote import AccessControl, PerceptionServer
    from perception.service import make_perception
    from perception.types import PerceptionError

    try:
        raw = _load_config(args.config)
        if args.backend:
            raw["backend"] = args.backend
        raw.pop("connect", None)  # the server itself runs the service in-process
        try:
            config = parse_config(raw, where=args.config or "perception")
        except PerceptionError as exc:
            raise SystemExit(f"geff perception serve: {exc}") from None
        access = AccessControl.from_mapping(_load_config(args.access, section="access")) if args.access else None
        limits = _limits(args)
        make_perception(config)  # load weights and fail on bad config before listening
        server = PerceptionServer(
            lambda: make_perception(config), listen=args.listen, tls=config.tls, access=access, limits=limits
        )
    except SystemExit as exc:
        print(exc, file=sys.stderr)
        return 2  # invalid input
    except PerceptionError as exc:
        print(f"geff perception serve: {exc}", file=sys.stderr)
        return 1
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    guard = ", access control on" if access is not None else ""
    print(f"perception: serving on {args.listen} (backend {config.backend}{guard})", flush=True)
    try:
        stop.wait()
    except KeyboardInterrupt:
        pass
    finally:
        server.close()
    print(f"perception: stopped after {server.requests} requests", flush=True)
    return 0
