"""The perception service admits only its clients, and no client can starve the rest: Zenoh
access control on loopback, bounded requests, texts and robots (idle ones evicted), and a
bounded queue that answers "busy"."""

from __future__ import annotations

import socket
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from drivers.camera import CameraIntrinsics, RGBDFrame
from perception import codec
from perception.remote import AccessControl, PerceptionServer, RemotePerception, ServerLimits
from perception.types import PerceptionError, PerceptionUnavailable, QueryResult


def free_endpoint() -> str:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return f"tcp/127.0.0.1:{port}"


class CountingService:
    """A stand-in map: counts what was done to it; `query` can be made to wait."""

    def __init__(self) -> None:
        self.resets = 0
        self.queries = 0
        self.entered = threading.Event()
        self.release = threading.Event()
        self.release.set()

    def reset(self) -> None:
        self.resets += 1

    def query(self, positives, negatives=None) -> QueryResult:  # type: ignore[no-untyped-def]
        self.queries += 1
        self.entered.set()
        self.release.wait(10.0)
        return QueryResult(np.zeros((1, 3)), np.zeros(1))


def _reply(server: PerceptionServer, key: str, payload: bytes = b"") -> dict:
    header, _ = codec.decode(server.handle(key, payload))
    return header


# ------------------------------------------------------------------ access control


@pytest.fixture
def guarded(tmp_path: Path):  # type: ignore[no-untyped-def]
    users = tmp_path / "users.txt"
    users.write_text("b1-exec:b1-secret\nmonitor:monitor-secret\nother-exec:other-secret\n")
    access = AccessControl(
        writers={"b1": ["b1-exec"], "other": ["other-exec"]}, readers=["monitor"], users_file=str(users)
    )
    services: dict[str, CountingService] = {}

    def factory() -> CountingService:
        svc = CountingService()
        services[f"s{len(services)}"] = svc
        return svc

    endpoint = free_endpoint()
    with PerceptionServer(factory, listen=endpoint, access=access) as server:
        yield server, endpoint


def _client(endpoint: str, robot: str, user: str, password: str) -> RemotePerception:
    return RemotePerception(endpoint, robot=robot, timeout=1.0, auth={"user": user, "password": password})


def test_only_the_robots_own_executive_may_reset_or_integrate_its_map(guarded) -> None:  # type: ignore[no-untyped-def]
    server, endpoint = guarded
    own = _client(endpoint, "b1", "b1-exec", "b1-secret")
    own.reset()
    b1_map = server.service("b1")
    assert b1_map.resets == 1
    for user, password in (("monitor", "monitor-secret"), ("other-exec", "other-secret")):
        stranger = _client(endpoint, "b1", user, password)
        with pytest.raises(PerceptionUnavailable):
            stranger.reset()
        with pytest.raises(PerceptionUnavailable):
            stranger._call("integrate")  # refused by the ACL before it reaches the service
        stranger.close()
    assert b1_map.resets == 1
    own.close()


def test_a_reader_may_query_but_not_change_a_map(guarded) -> None:  # type: ignore[no-untyped-def]
    server, endpoint = guarded
    monitor = _client(endpoint, "b1", "monitor", "monitor-secret")
    assert len(monitor.query(["mug"]).points) == 1
    assert monitor.ping()
    monitor.close()


@pytest.mark.parametrize("user,password", [("b1-exec", "wrong"), ("nobody", "x")])
def test_a_client_that_cannot_authenticate_cannot_connect(guarded, user: str, password: str) -> None:  # type: ignore[no-untyped-def]
    _, endpoint = guarded
    with pytest.raises(PerceptionUnavailable):
        _client(endpoint, "b1", user, password).ping()


def test_a_client_without_credentials_cannot_connect(guarded) -> None:  # type: ignore[no-untyped-def]
    _, endpoint = guarded
    with pytest.raises(PerceptionUnavailable):
        RemotePerception(endpoint, robot="b1", timeout=1.0).ping()


def test_the_generated_acl_denies_by_default_and_names_each_robots_writers() -> None:
    acl = AccessControl(writers={"b1": ["exec"]}, identity="cert_common_name").zenoh_acl()
    assert acl["default_permission"] == "deny"
    assert acl["rules"][0]["key_exprs"] == ["geff/perception/b1/**"]
    assert acl["subjects"][0] == {"id": "writers-b1", "cert_common_names": ["exec"]}


# ------------------------------------------------------------------ limits


def _server(**limits) -> PerceptionServer:  # type: ignore[no-untyped-def]
    clock = [0.0]
    server = PerceptionServer(
        CountingService, listen=free_endpoint(), limits=ServerLimits(**limits), clock=lambda: clock[0]
    )
    server.test_clock = clock  # type: ignore[attr-defined]
    return server


def test_robots_per_server_are_bounded_and_idle_ones_evicted() -> None:
    with _server(max_robots=2, idle_evict_s=60.0) as server:
        assert _reply(server, "geff/perception/a/reset") == {"ok": True}
        server.test_clock[0] = 30.0  # type: ignore[attr-defined]
        assert _reply(server, "geff/perception/b/reset") == {"ok": True}
        full = _reply(server, "geff/perception/c/reset")
        assert "full" in full["error"] and server.robots == ["a", "b"]
        server.test_clock[0] = 61.0  # type: ignore[attr-defined]  # a has been idle for 61 s, b for 31 s
        assert _reply(server, "geff/perception/c/reset") == {"ok": True}
        assert server.robots == ["b", "c"] and server.evicted == ["a"]


def test_a_request_over_the_size_limit_is_refused_unread() -> None:
    with _server(max_request_bytes=1000) as server:
        reply = _reply(server, "geff/perception/a/integrate", b"\0" * 1001)
        assert "limited to 1000 bytes" in reply["error"] and server.robots == []


def test_a_full_queue_answers_busy_at_once() -> None:
    endpoint = free_endpoint()
    svc = CountingService()
    svc.release.clear()
    with PerceptionServer(lambda: svc, listen=endpoint, limits=ServerLimits(queue_size=1)) as server:
        clients = [RemotePerception(endpoint, robot="r", timeout=15.0) for _ in range(3)]
        errors: list[BaseException] = []

        def ask(client: RemotePerception) -> None:
            try:
                client.query(["mug"])
            except BaseException as exc:  # noqa: BLE001 - reported below
                errors.append(exc)

        first = threading.Thread(target=ask, args=(clients[0],))
        first.start()
        assert svc.entered.wait(10.0)  # the worker is busy with the first
        second = threading.Thread(target=ask, args=(clients[1],))
        second.start()
        for _ in range(500):  # until the second waits in the queue
            if server._inbox.qsize() == 1:  # noqa: SLF001
                break
            time.sleep(0.01)
        with pytest.raises(PerceptionUnavailable, match="busy"):
            clients[2].query(["mug"])
        assert not svc.release.is_set()  # answered while the first still held the worker
        svc.release.set()
        first.join(15.0)
        second.join(15.0)
        assert errors == [] and svc.queries == 2 and server.busy_replies == 1
        for client in clients:
            client.close()


# ------------------------------------------------------------------ texts and frames


def test_a_query_with_too_many_texts_is_refused(text_encoder) -> None:  # type: ignore[no-untyped-def]
    from perception.service import make_perception

    svc = make_perception({})
    with pytest.raises(PerceptionError, match="at most 64"):
        svc.query([f"thing {i}" for i in range(2000)])
    with pytest.raises(PerceptionError, match="limited to 200"):
        svc.query(["x" * 5000])
    with pytest.raises(PerceptionError, match="at most 200"):
        svc.locate("y" * 5000)


def test_a_frame_bigger_than_any_camera_is_refused(text_encoder) -> None:  # type: ignore[no-untyped-def]
    from perception.service import make_perception

    H, W = 2200, 2200
    K = CameraIntrinsics(W, H, 1000.0, 1000.0, W / 2, H / 2)
    frame = RGBDFrame(np.zeros((H, W, 3), np.uint8), np.ones((H, W), np.float32), K, np.eye(4), 0.0, "big")
    with pytest.raises(PerceptionError, match="frames are limited to"):
        make_perception({}).integrate(frame)


def test_cli_serve_with_access_control_admits_only_its_clients(tmp_path: Path) -> None:
    import os
    import subprocess
    import sys

    users = tmp_path / "users.txt"
    users.write_text("b1-exec:b1-secret\n")
    access = tmp_path / "access.yaml"
    access.write_text(f"access:\n  users_file: {users}\n  writers: {{b1: [b1-exec]}}\n")
    endpoint = free_endpoint()
    proc = subprocess.Popen([sys.executable, "-m", "executive.cli", "perception", "serve", "--listen", endpoint,
                             "--access", str(access)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ, HF_HUB_OFFLINE="1"))  # fmt: skip
    try:
        line = proc.stdout.readline()
        assert "access control on" in line, proc.stderr.read() if proc.poll() is not None else line
        assert _client(endpoint, "b1", "b1-exec", "b1-secret").ping()
        with pytest.raises(PerceptionUnavailable):
            RemotePerception(endpoint, robot="b1", timeout=1.0).ping()
    finally:
        proc.terminate()
        proc.communicate(timeout=30)
