"""The service over Zenoh: same answers as in-process, namespaces per robot, clear failures."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time

import numpy as np
import pytest
from perception_frames import HEAD_K

from perception.remote import PerceptionServer, RemotePerception, zenoh_config
from perception.service import make_perception
from perception.synthetic import look_at
from perception.types import PerceptionError, PerceptionUnavailable


def free_endpoint() -> str:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return f"tcp/127.0.0.1:{port}"


@pytest.fixture(scope="module")
def server(text_encoder):
    endpoint = free_endpoint()
    with PerceptionServer(lambda: make_perception({}), listen=endpoint) as srv:
        yield srv, endpoint


def _frames(kitchen, prefix):
    return [
        kitchen.render(look_at((4.8, y, 1.1), (5.6, 2.4, 0.9)), HEAD_K, f"{prefix}{i}", stamp=float(i))
        for i, y in enumerate(np.linspace(1.9, 2.7, 4))
    ]


def test_remote_and_in_process_give_the_same_answers(server, kitchen):
    _, endpoint = server
    remote = make_perception({"connect": endpoint, "robot": "same", "timeout": 30})
    assert isinstance(remote, RemotePerception)
    local = make_perception({})
    for f in _frames(kitchen, "r"):
        remote.integrate(f)
        local.integrate(f)
    q_r, q_l = remote.query(["mug"], ["object", "counter"]), local.query(["mug"], ["object", "counter"])
    assert np.array_equal(q_r.points, q_l.points) and np.array_equal(q_r.scores, q_l.scores)
    c_r, c_l = remote.locate("cup"), local.locate("cup")
    assert c_r and len(c_r) == len(c_l)
    for a, b in zip(c_r, c_l):
        assert np.array_equal(a.centroid, b.centroid) and a.n_points == b.n_points and a.score == b.score
        assert np.array_equal(a.points, b.points) and a.label == b.label
    p_r, p_l = remote.query_part(c_r[0], "handle", eps=0.05), local.query_part(c_l[0], "handle", eps=0.05)
    assert [p.centroid.tolist() for p in p_r] == [p.centroid.tolist() for p in p_l]
    g_r, g_l = remote.grid({"lawn": 2.0, "person": float("inf")}), local.grid({"lawn": 2.0, "person": float("inf")})
    assert np.array_equal(g_r.cost, g_l.cost) and np.array_equal(g_r.features, g_l.features)
    assert (g_r.origin_x, g_r.origin_y, g_r.shape) == (g_l.origin_x, g_l.origin_y, g_l.shape)
    pts = np.array([[5.0, 2.3, 1.0], [1.0, 1.0, 1.0]])
    assert np.array_equal(remote.distance(pts), local.distance(pts))
    assert np.array_equal(remote.distance(pts, max_distance=0.3), local.distance(pts, max_distance=0.3))
    remote.reset()
    assert len(remote.query(["mug"]).scores) == 0


def test_each_robot_has_its_own_map(server, kitchen):
    srv, endpoint = server
    a = RemotePerception(endpoint, robot="alpha", timeout=30)
    b = RemotePerception(endpoint, robot="bravo", timeout=30)
    a.integrate(_frames(kitchen, "a")[0])
    assert len(a.query(["mug"]).scores) > 0
    assert len(b.query(["mug"]).scores) == 0
    b.integrate(_frames(kitchen, "a")[0])  # same frame id, other robot: fine
    assert {"alpha", "bravo"} <= set(srv.robots)


def test_service_errors_come_back_as_perception_errors_and_the_server_keeps_serving(server, kitchen):
    _, endpoint = server
    c = RemotePerception(endpoint, robot="errors", timeout=30)
    with pytest.raises(PerceptionError, match="non-empty") as info:
        c.locate("")
    assert not isinstance(info.value, PerceptionUnavailable)
    bad = _frames(kitchen, "e")[0]
    with pytest.raises(PerceptionError, match="rigid"):
        c.integrate(type(bad)(bad.rgb, bad.depth, bad.intrinsics, bad.T_world_cam * 2, 0.0, "e0"))
    with pytest.raises(PerceptionError, match="list of strings"):
        c.query("mug")
    c.integrate(bad)
    assert c.ping()


def test_server_down_is_unavailable_not_a_hang():
    c = RemotePerception(free_endpoint(), timeout=2)
    t0 = time.monotonic()
    with pytest.raises(PerceptionUnavailable, match="no server"):
        c.query(["mug"])
    assert time.monotonic() - t0 < 10


def test_server_that_goes_away_is_unavailable_and_a_new_one_is_found(text_encoder):
    endpoint = free_endpoint()
    srv = PerceptionServer(lambda: make_perception({}), listen=endpoint)
    c = RemotePerception(endpoint, timeout=5)
    assert c.ping()
    srv.close()
    with pytest.raises(PerceptionUnavailable):
        c.ping(timeout=1)
    with PerceptionServer(lambda: make_perception({}), listen=endpoint):
        assert c.ping()


def test_slow_answers_time_out_as_unavailable(text_encoder):
    endpoint = free_endpoint()

    class Slow:
        def reset(self) -> None:
            time.sleep(1.5)

    with PerceptionServer(Slow, listen=endpoint):  # type: ignore[arg-type]
        c = RemotePerception(endpoint, timeout=0.5)
        with pytest.raises(PerceptionUnavailable, match="within 0.5 s"):
            c.reset()


def test_config_is_loopback_without_multicast_and_passes_tls_through():
    conf = zenoh_config(
        "peer", listen=["tls/127.0.0.1:7448"], tls={"root_ca_certificate": "/etc/ca.pem", "enable_mtls": True}
    )
    text = str(conf)
    assert '"multicast"' in text or "multicast" in text
    assert conf.get_json("scouting/multicast/enabled") == "false"
    assert conf.get_json("transport/link/tls/root_ca_certificate") == '"/etc/ca.pem"'
    assert conf.get_json("transport/link/tls/enable_mtls") == "true"
    assert conf.get_json("listen/endpoints") == '["tls/127.0.0.1:7448"]'


def test_bad_robot_names_are_refused():
    with pytest.raises(PerceptionError, match="robot"):
        RemotePerception("tcp/127.0.0.1:1", robot="a/b")


def test_cli_serve_answers_a_client_and_stops_on_sigterm(tmp_path):
    endpoint = free_endpoint()
    env = dict(os.environ, HF_HUB_OFFLINE="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "executive.cli", "perception", "serve", "--listen", endpoint],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        line = proc.stdout.readline()  # printed once listening
        assert "serving on" in line, proc.stderr.read() if proc.poll() is not None else line
        c = RemotePerception(endpoint, robot="cli", timeout=30)
        assert c.ping() and len(c.query(["mug"]).scores) == 0
    finally:
        proc.terminate()
        out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    assert "stopped" in out


def test_cli_serve_reports_a_bad_config_file(tmp_path):
    cfg = tmp_path / "p.yaml"
    cfg.write_text("perception:\n  projection:\n    voxel_sise: 0.1\n")
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "executive.cli",
            "perception",
            "serve",
            "--config",
            str(cfg),
            "--listen",
            free_endpoint(),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2 and "voxel_sise" in r.stderr and str(cfg) in r.stderr  # invalid input
