"""`geff perception serve`: the perception service over Zenoh for one or more robots."""

from __future__ import annotations

import argparse
import signal
import sys
import threading


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("serve", help="serve the perception service over Zenoh (one map per robot name)")
    p.add_argument("--listen", default="tcp/127.0.0.1:7447", help="Zenoh endpoint (default tcp/127.0.0.1:7447)")
    p.add_argument("--config", metavar="FILE.yaml", help="perception configuration (a `perception:` mapping or the mapping itself)")
    p.add_argument("--backend", choices=("projection", "geff"), help="map backend (overrides the config)")
    p.set_defaults(func=_serve)


def _load_config(path: str | None) -> dict:
    if not path:
        return {}
    import yaml

    try:
        with open(path, encoding="utf-8") as f:
            data = yaml.safe_load(f) or {}
    except OSError as exc:
        raise SystemExit(f"{path}:1: cannot read: {exc.strerror}")
    except yaml.YAMLError as exc:
        line = getattr(getattr(exc, "problem_mark", None), "line", 0) + 1
        raise SystemExit(f"{path}:{line}: not valid YAML: {getattr(exc, 'problem', exc)}")
    if not isinstance(data, dict):
        raise SystemExit(f"{path}:1: expected a mapping")
    return dict(data.get("perception", data))


def _serve(args: argparse.Namespace) -> int:
    from perception.config import parse_config
    from perception.remote import PerceptionServer
    from perception.service import make_perception
    from perception.types import PerceptionError

    try:
        raw = _load_config(args.config)
        if args.backend:
            raw["backend"] = args.backend
        raw.pop("connect", None)  # the server itself runs the service in-process
        config = parse_config(raw, where=args.config or "perception")
        make_perception(config)  # load weights and fail on bad config before listening
        server = PerceptionServer(lambda: make_perception(config), listen=args.listen, tls=config.tls)
    except SystemExit as exc:
        print(exc, file=sys.stderr)
        return 1
    except PerceptionError as exc:
        print(f"geff perception serve: {exc}", file=sys.stderr)
        return 1
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    print(f"perception: serving on {args.listen} (backend {config.backend})", flush=True)
    try:
        stop.wait()
    except KeyboardInterrupt:
        pass
    finally:
        server.close()
    print(f"perception: stopped after {server.requests} requests", flush=True)
    return 0
