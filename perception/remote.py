"""The perception service across machines, over Zenoh (eclipse-zenoh 1.x).

Server: one Zenoh peer listening on an endpoint (loopback by default), multicast scouting off,
a queryable on `geff/perception/*/*`. The first chunk after the prefix is the robot name:
each robot gets its own service (own map), created on its first call. The second is the method.
Client (`RemotePerception`): a Zenoh client session connected to that endpoint, implementing
`PerceptionService` with the same calls; requests and replies are `perception.codec` messages.
A server that is down or does not answer within the timeout gives `PerceptionUnavailable`;
an error the service raised comes back as `PerceptionError` with the server's message.
TLS: the `tls` mapping is passed verbatim to Zenoh's `transport/link/tls` section (use a
`tls/HOST:PORT` endpoint); keys and meaning are Zenoh's own.

Access control (`AccessControl`): Zenoh's own authentication (user/password, or TLS client
certificates) and ACL. Clients that cannot authenticate cannot connect; of those that can, only
a robot's writers may `integrate` or `reset` its map, readers may only query. A denied request
gets no reply (the client's `PerceptionUnavailable`). Limits (`ServerLimits`): request bytes,
robots per server (idle ones evicted), and a bounded queue: a request that finds it full is
answered at once with a "busy" `PerceptionUnavailable` instead of waiting behind the others.
"""

from __future__ import annotations

import json
import queue
import re
import secrets
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable, Literal, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from drivers.camera import RGBDFrame
from perception import codec
from perception.types import (
    Cluster,
    PerceptionError,
    PerceptionService,
    PerceptionUnavailable,
    QueryResult,
    SemanticGrid,
)

PREFIX = "geff/perception"
_ROBOT = re.compile(r"^[A-Za-z0-9_\-]+$")
METHODS = ("integrate", "query", "locate", "query_part", "grid", "distance", "reset", "ping")
#: What a robot's writers may do beyond reading: change its map.
WRITE_METHODS = ("integrate", "reset")
READ_METHODS = tuple(m for m in METHODS if m not in WRITE_METHODS)


@dataclass(frozen=True)
class ServerLimits:
    """Bounds on what one server accepts: request size (bytes), robots (maps) held, seconds a
    robot may be idle before its map may be evicted, and requests waiting for the worker."""

    max_request_bytes: int = 16 * 1024 * 1024  # a 1920 x 1080 RGB-D frame is about 14 MB
    max_robots: int = 8
    idle_evict_s: float = 600.0
    queue_size: int = 8


@dataclass(frozen=True)
class AccessControl:
    """Who may use the server, as Zenoh authentication plus a generated Zenoh ACL.

    users_file: Zenoh's `usrpwd` dictionary (one `user:password` per line; keep it private).
    writers: robot name -> the identities that may integrate into and reset its map (and read
    it): the robot's own executive. readers: identities that may read every map.
    identity: "username" (the usrpwd user) or "cert_common_name" (TLS client certificates: then
    give the server's `tls` with `enable_mtls: true` and no users_file)."""

    writers: Mapping[str, Sequence[str]]
    readers: Sequence[str] = ()
    users_file: str | None = None
    identity: Literal["username", "cert_common_name"] = "username"

    def __post_init__(self) -> None:
        for robot in self.writers:
            check_robot(robot)
        if self.identity == "username" and not self.users_file:
            raise PerceptionError("perception access: identity 'username' needs a users_file")

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any]) -> "AccessControl":
        unknown = set(data) - {"writers", "readers", "users_file", "identity"}
        if unknown:
            raise PerceptionError(f"perception access: unknown keys {sorted(unknown)}")
        writers = data.get("writers")
        if not isinstance(writers, Mapping) or not all(isinstance(v, list) for v in writers.values()):
            raise PerceptionError("perception access: writers must map each robot to a list of identities")
        return cls(
            {str(k): tuple(map(str, v)) for k, v in writers.items()},
            tuple(map(str, data.get("readers", ()))),
            data.get("users_file"),
            data.get("identity", "username"),
        )

    def zenoh_acl(self) -> dict[str, Any]:
        """Zenoh's `access_control` section: deny by default, allow each subject its keys."""
        key = "usernames" if self.identity == "username" else "cert_common_names"
        allow = {"permission": "allow", "flows": ["ingress", "egress"], "messages": ["query", "reply"]}
        rules, subjects, policies = [], [], []
        for robot, identities in sorted(self.writers.items()):
            rules.append({"id": f"own-map-{robot}", **allow, "key_exprs": [f"{PREFIX}/{robot}/**"]})
            subjects.append({"id": f"writers-{robot}", key: list(identities)})
            policies.append({"rules": [f"own-map-{robot}"], "subjects": [f"writers-{robot}"]})
        if self.readers:
            rules.append({"id": "read-maps", **allow, "key_exprs": [f"{PREFIX}/*/{m}" for m in READ_METHODS]})
            subjects.append({"id": "readers", key: list(self.readers)})
            policies.append({"rules": ["read-maps"], "subjects": ["readers"]})
        return {
            "enabled": True,
            "default_permission": "deny",
            "rules": rules,
            "subjects": subjects,
            "policies": policies,
        }


def zenoh_config(
    mode: str,
    listen: Sequence[str] = (),
    connect: Sequence[str] = (),
    tls: Mapping[str, Any] | None = None,
    auth: Mapping[str, str] | None = None,
    access: AccessControl | None = None,
    max_message_bytes: int | None = None,
):  # type: ignore[no-untyped-def]
    """A Zenoh config: the given mode and endpoints, multicast and gossip scouting off.
    auth: a client's `{user, password}`; access: the server's authentication and ACL;
    max_message_bytes: Zenoh drops bigger messages before they reach the service."""
    import zenoh

    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    if tls:
        conf.insert_json5("transport/link/tls", json.dumps(dict(tls)))
    if auth:
        conf.insert_json5("transport/auth/usrpwd", json.dumps({"user": auth["user"], "password": auth["password"]}))
    if access is not None:
        if access.users_file:
            # The server's own credentials only matter when it connects out, which it never does.
            own = {
                "user": "geff-perception-server",
                "password": secrets.token_hex(16),
                "dictionary_file": access.users_file,
            }
            conf.insert_json5("transport/auth/usrpwd", json.dumps(own))
        conf.insert_json5("access_control", json.dumps(access.zenoh_acl()))
    if max_message_bytes is not None:
        conf.insert_json5("transport/link/rx/max_message_size", json.dumps(int(max_message_bytes)))
    return conf


def check_robot(name: str) -> str:
    if not isinstance(name, str) or not _ROBOT.match(name):
        raise PerceptionError(f"perception.robot: {name!r} must be letters, digits, '_' or '-'")
    return name


def _error_reply(exc: PerceptionError) -> bytes:
    return codec.encode({"error": str(exc), "type": type(exc).__name__})


class PerceptionServer:
    """Serves `PerceptionService`s over Zenoh, one per robot name.

    `factory()` makes a fresh in-process service for a robot seen for the first time. Queries are
    handled one at a time on a worker thread (the services are not re-entrant anyway) from a
    bounded queue (`limits`); `access` restricts who may connect and what each may do. Use as a
    context manager or call `close()`.
    """

    def __init__(
        self,
        factory: Callable[[], PerceptionService],
        listen: str = "tcp/127.0.0.1:7447",
        tls: Mapping[str, Any] | None = None,
        access: AccessControl | None = None,
        limits: ServerLimits | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        import zenoh

        self._factory = factory
        self.limits = limits or ServerLimits()
        self._clock = clock
        self._services: dict[str, PerceptionService] = {}
        self._last_used: dict[str, float] = {}
        self.evicted: list[str] = []
        self.busy_replies = 0
        self.listen = listen
        # Zenoh's own cap, above ours so that a request just over ours gets our clear error.
        hard_cap = 2 * self.limits.max_request_bytes + 65536
        try:
            self._session = zenoh.open(
                zenoh_config("peer", listen=[listen], tls=tls, access=access, max_message_bytes=hard_cap)
            )
        except Exception as exc:
            raise PerceptionUnavailable(f"perception server: cannot listen on {listen}: {exc}") from exc
        # The Zenoh callback only enqueues; a worker thread answers, so a long integrate never
        # blocks Zenoh's own threads and `close()` can stop the worker cleanly.
        self._inbox: queue.Queue = queue.Queue(maxsize=self.limits.queue_size)
        self._queryable = self._session.declare_queryable(f"{PREFIX}/*/*", self._enqueue)
        self._closed = threading.Event()
        self._thread = threading.Thread(target=self._serve, name="perception-server", daemon=True)
        self._thread.start()
        self.requests = 0

    def _enqueue(self, query: Any) -> None:
        """Zenoh's callback: queue the request, or answer "busy" at once when the queue is full."""
        try:
            self._inbox.put_nowait(query)
        except queue.Full:
            self.busy_replies += 1
            busy = PerceptionUnavailable(
                f"perception server: busy ({self.limits.queue_size} requests waiting); try again"
            )
            try:
                query.reply(query.key_expr, _error_reply(busy))
            except Exception:  # the client may have gone
                pass

    @property
    def robots(self) -> list[str]:
        return sorted(self._services)

    def service(self, robot: str) -> PerceptionService:
        """The robot's service (created on first use; idle robots are evicted to make room)."""
        now = self._clock()
        svc = self._services.get(robot)
        if svc is None:
            if len(self._services) >= self.limits.max_robots:
                self.evict_idle(now)
            if len(self._services) >= self.limits.max_robots:
                raise PerceptionError(
                    f"perception server: full ({self.limits.max_robots} robots, none idle for "
                    f"{self.limits.idle_evict_s:g} s); robot {robot!r} refused"
                )
            svc = self._services[robot] = self._factory()
        self._last_used[robot] = now
        return svc

    def evict_idle(self, now: float | None = None) -> list[str]:
        """Drop the maps of robots idle for `limits.idle_evict_s` or longer; returns their names."""
        now = self._clock() if now is None else now
        idle = [r for r, t in self._last_used.items() if now - t >= self.limits.idle_evict_s]
        for robot in idle:
            self._services.pop(robot, None)
            self._last_used.pop(robot, None)
        self.evicted += idle
        return idle

    def _serve(self) -> None:
        last_sweep = self._clock()
        while not self._closed.is_set():
            if self._clock() - last_sweep >= 1.0:
                last_sweep = self._clock()
                self.evict_idle(last_sweep)
            try:
                query = self._inbox.get(timeout=0.1)
            except queue.Empty:
                continue
            try:
                reply = self.handle(str(query.key_expr), query.payload.to_bytes() if query.payload else b"")
                query.reply(query.key_expr, reply)
            except Exception:  # the client may have gone; keep serving
                continue

    def handle(self, key: str, payload: bytes) -> bytes:
        """One request -> one reply message (errors become an error reply, never an exception)."""
        self.requests += 1
        try:
            if len(payload) > self.limits.max_request_bytes:
                raise PerceptionError(
                    f"perception server: request of {len(payload)} bytes; requests are limited "
                    f"to {self.limits.max_request_bytes} bytes"
                )
            parts = key.split("/")
            if len(parts) != 4 or "/".join(parts[:2]) != PREFIX:
                raise PerceptionError(f"perception server: bad key {key!r}")
            robot, method = check_robot(parts[2]), parts[3]
            if method not in METHODS:
                raise PerceptionError(f"perception server: unknown method {method!r}")
            header, arrays = codec.decode(payload) if payload else ({}, {})
            return self._dispatch(self.service(robot), method, header, arrays)
        except PerceptionError as exc:
            return _error_reply(exc)
        except Exception as exc:  # a bug must not kill the server; say what it was
            return codec.encode(
                {"error": f"perception server: internal error {type(exc).__name__}: {exc}", "type": "PerceptionError"}
            )

    def _dispatch(self, svc: PerceptionService, method: str, h: dict, a: dict) -> bytes:
        if method == "ping":
            return codec.encode({"ok": True})
        if method == "integrate":
            svc.integrate(codec.frame_from_parts(h, a))
            return codec.encode({"ok": True})
        if method == "reset":
            svc.reset()
            return codec.encode({"ok": True})
        if method == "query":
            return codec.encode(*codec.query_parts(svc.query(h["positives"], h.get("negatives"))))
        if method == "locate":
            found = svc.locate(h["text"], h.get("negatives"), h.get("eps"), h.get("min_samples"))
            return codec.encode(*codec.clusters_parts(found))
        if method == "query_part":
            (cluster,) = codec.clusters_from_parts(h["cluster"], a)
            kwargs = {"eps": h["eps"]} if h.get("eps") is not None else {}
            found = svc.query_part(cluster, h["part"], h.get("negatives"), min_samples=h.get("min_samples"), **kwargs)
            return codec.encode(*codec.clusters_parts(found))
        if method == "grid":
            return codec.encode(*codec.grid_parts(svc.grid(codec.affordance_from_parts(h, a))))
        if method == "distance":
            return codec.encode({}, {"distance": svc.distance(a["points"], h.get("max_distance"))})
        raise PerceptionError(f"perception server: unknown method {method!r}")

    def close(self) -> None:
        if self._closed.is_set():
            return
        self._closed.set()
        self._thread.join(timeout=5.0)
        try:
            self._queryable.undeclare()
        finally:
            self._session.close()

    def __enter__(self) -> "PerceptionServer":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class RemotePerception:
    """`PerceptionService` client over Zenoh; connects lazily and reconnects after failures."""

    def __init__(
        self,
        endpoint: str,
        robot: str = "robot",
        timeout: float = 10.0,
        tls: Mapping[str, Any] | None = None,
        auth: Mapping[str, str] | None = None,
    ) -> None:
        self.endpoint = endpoint
        self.robot = check_robot(robot)
        self.timeout = float(timeout)
        self._tls = dict(tls) if tls else None
        self._auth = dict(auth) if auth else None
        self._session = None
        self._lock = threading.Lock()

    def _open(self):  # type: ignore[no-untyped-def]
        import zenoh

        if self._session is None:
            try:
                self._session = zenoh.open(
                    zenoh_config("client", connect=[self.endpoint], tls=self._tls, auth=self._auth)
                )
            except Exception as exc:
                raise PerceptionUnavailable(
                    f"perception: no server at {self.endpoint} ({exc}); start one with "
                    f"`geff perception serve --listen {self.endpoint}`"
                ) from exc
        return self._session

    def _call(
        self,
        method: str,
        header: Mapping[str, Any] | None = None,
        arrays: Mapping[str, np.ndarray] | None = None,
        timeout: float | None = None,
    ) -> tuple[dict, dict]:
        import zenoh

        payload = codec.encode(header or {}, arrays)
        key = f"{PREFIX}/{self.robot}/{method}"
        wait = self.timeout if timeout is None else timeout
        with self._lock:
            session = self._open()
            error = None
            try:
                replies = session.get(key, payload=payload, timeout=wait, consolidation=zenoh.ConsolidationMode.NONE)
                for reply in replies:
                    if reply.ok is not None:
                        h, a = codec.decode(reply.ok.payload.to_bytes())
                        if "error" in h:
                            kind = (
                                PerceptionUnavailable if h.get("type") == "PerceptionUnavailable" else PerceptionError
                            )
                            raise kind(f"{h['error']} (from the server at {self.endpoint})")
                        return h, a
                    error = reply.err.payload.to_string() if reply.err is not None else None
            except (PerceptionError, zenoh.ZError) as exc:
                if isinstance(exc, PerceptionError):
                    raise
                error = str(exc)
            # No answer: the server is down, or busy past the timeout. Reconnect next time.
            self._drop_session()
        raise PerceptionUnavailable(
            f"perception: {method} got no answer from {self.endpoint} within {wait:.1f} s"
            + (
                f" ({error})"
                if error
                else " (no server answering for robot "
                + repr(self.robot)
                + ", or the server's access control denies this client)"
            )
        )

    def _drop_session(self) -> None:
        if self._session is not None:
            try:
                self._session.close()
            except Exception:
                pass
            self._session = None

    def close(self) -> None:
        with self._lock:
            self._drop_session()

    def ping(self, timeout: float | None = None) -> bool:
        self._call("ping", timeout=timeout)
        return True

    # -- PerceptionService ---------------------------------------------------------------------
    def integrate(self, frame: RGBDFrame) -> None:
        if not isinstance(frame, RGBDFrame):
            raise PerceptionError(f"integrate: expected an RGBDFrame, got {type(frame).__name__}")
        self._call("integrate", *codec.frame_parts(frame))

    def query(self, positives: Sequence[str], negatives: Sequence[str] | None = None) -> QueryResult:
        h, a = self._call("query", {"positives": _texts(positives), "negatives": _texts(negatives)})
        return codec.query_from_parts(h, a)

    def locate(
        self,
        text: str,
        negatives: Sequence[str] | None = None,
        eps: float | None = None,
        min_samples: int | None = None,
    ) -> list[Cluster]:
        h, a = self._call(
            "locate", {"text": text, "negatives": _texts(negatives), "eps": _num(eps), "min_samples": _num(min_samples)}
        )
        return codec.clusters_from_parts(h, a)

    def query_part(
        self,
        cluster: Cluster,
        part: str,
        negatives: Sequence[str] | None = None,
        eps: float = 0.01,
        min_samples: int | None = None,
    ) -> list[Cluster]:
        if not isinstance(cluster, Cluster):
            raise PerceptionError(f"query_part: cluster must be a Cluster from locate, got {type(cluster).__name__}")
        ch, ca = codec.clusters_parts([cluster])
        h, a = self._call(
            "query_part",
            {
                "cluster": ch,
                "part": part,
                "negatives": _texts(negatives),
                "eps": _num(eps),
                "min_samples": _num(min_samples),
            },
            ca,
        )
        return codec.clusters_from_parts(h, a)

    def grid(self, affordances: Mapping[str, float] | None = None) -> SemanticGrid:
        if affordances is not None and not isinstance(affordances, Mapping):
            raise PerceptionError(f"grid: affordances must map text to cost, got {type(affordances).__name__}")
        try:
            parts = codec.affordance_parts(affordances)
        except (TypeError, ValueError):
            raise PerceptionError("grid: affordance costs must be numbers") from None
        h, a = self._call("grid", *parts)
        return codec.grid_from_parts(h, a)

    def distance(self, points: NDArray[np.float64], max_distance: float | None = None) -> NDArray[np.float64]:
        p = np.asarray(points)
        if not np.issubdtype(p.dtype, np.floating):
            raise PerceptionError(f"distance: expected an (N, 3) float array, got {p.dtype} shape {p.shape}")
        header = {} if max_distance is None else {"max_distance": float(max_distance)}
        h, a = self._call("distance", header, {"points": p})
        return np.array(a["distance"], np.float64)

    def reset(self) -> None:
        self._call("reset")


def _texts(texts: Sequence[str] | None) -> list | str | None:
    # Passed through as given (the server validates); a bare string stays a string so the
    # server's "expected a list of strings" error is the one the caller sees.
    if texts is None or isinstance(texts, str):
        return texts
    return list(texts)


def _num(x: object) -> object:
    if x is None or isinstance(x, (int, float, str)):
        return x
    try:
        return float(x)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return repr(x)
