"""anim.preview.server: the security checks, by raw HTTP requests (docs/preview.md "Security").

The browser's view of the same checks is in test_preview_page.py; here
requests can carry any Host header, any path and any method.
"""

from __future__ import annotations

import http.client
import io
import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from anim import render_frame
from anim.cli import main
from anim.preview.app import Preview

from preview_scenes import FRAMES, W, write_scene

ROOT = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="module")
def preview(tmp_path_factory):
    path = write_scene(tmp_path_factory.mktemp("server") / "scene.toml")
    with Preview(str(path), stream=io.StringIO()) as p:
        p.path = path
        yield p


def get(preview, target, host=None, method="GET", headers=None):
    """(status, headers, body) of one request, with ``host`` as the Host header (default: the right one)."""
    conn = http.client.HTTPConnection("127.0.0.1", preview.port, timeout=60)
    try:
        conn.putrequest(method, target, skip_host=True, skip_accept_encoding=True)
        if host is not False:
            conn.putheader("Host", host or f"127.0.0.1:{preview.port}")
        for name, value in (headers or {}).items():
            conn.putheader(name, value)
        conn.endheaders()
        r = conn.getresponse()
        return r.status, dict(r.getheaders()), r.read()
    finally:
        conn.close()


def with_token(preview, path, **query):
    q = "&".join([f"token={preview.server.token}"] + [f"{k}={v}" for k, v in query.items()])
    return f"{path}?{q}"


def test_the_page_and_a_frame_with_the_token(preview):
    status, headers, body = get(preview, with_token(preview, "/"))
    assert status == 200 and b"page.js?token=" + preview.server.token.encode() in body
    assert "script-src 'self'" in headers["Content-Security-Policy"]
    assert headers["Referrer-Policy"] == "no-referrer"
    status, headers, body = get(preview, with_token(preview, "/frame", k=2), host=f"localhost:{preview.port}")
    assert status == 200 and headers["Content-Type"] == "image/png"
    assert np.array_equal(iio.imread(body, extension=".png"), render_frame(preview.path, 2).to_uint8())


@pytest.mark.parametrize("target", ["/", "/frame?k=0", "/events", "/state", "/page.js", "/nowhere",
                                    "/?token=", "/?token=wrong", "/frame?k=0&token=x"])
def test_no_token_or_a_wrong_one_is_403(preview, target):
    status, _, body = get(preview, target)
    assert status == 403 and b"token" in body


@pytest.mark.parametrize("host", ["evil.example", "evil.example:{port}", "127.0.0.1", "localhost",
                                  "127.0.0.1:1", "127.0.0.2:{port}", "[::1]:{port}", "localhost.evil:{port}",
                                  False])
def test_a_foreign_host_is_403_even_with_the_token(preview, host):
    host = host.format(port=preview.port) if host else host
    status, _, body = get(preview, with_token(preview, "/"), host=host)
    assert status == 403 and b"answers only to" in body


def test_two_host_headers_are_403(preview):
    status, _, _ = get(preview, with_token(preview, "/"), headers={"Host": "evil.example"})
    assert status == 403


@pytest.mark.parametrize("path", ["/../pyproject.toml", "/page.js/../../../pyproject.toml",
                                  "/%2e%2e/%2e%2e/pyproject.toml", "/anim/preview/session.py",
                                  "/session.py", "/page.html", "//etc/passwd", "/etc/passwd", "/.", "/frame/"])
def test_no_path_reaches_the_file_system(preview, path):
    status, _, body = get(preview, with_token(preview, path))
    assert status == 404
    assert b"[project]" not in body and b"import" not in body and b"root:" not in body


@pytest.mark.parametrize("target", [
    dict(path="/frame", k=FRAMES), dict(path="/frame", k=-1), dict(path="/frame", k="x"), dict(path="/frame"),
    dict(path="/frame", k=0, yaw="nan"), dict(path="/frame", k=0, dolly=0), dict(path="/frame", k=0, pitch=500),
    dict(path="/chain", k=0, x=W, y=0), dict(path="/chain", k=0, x=0, y=-1), dict(path="/chain", k=0, x=1),
    dict(path="/chain", k=1, x="1.5", y=0), dict(path="/frame", k="0&k=1")])
def test_bad_values_are_400_and_the_server_stays_up(preview, target):
    path = target.pop("path")
    status, _, body = get(preview, with_token(preview, path, **target))
    assert status == 400 and body.startswith(b"bad request: ")
    assert get(preview, with_token(preview, "/state"))[0] == 200
    assert get(preview, with_token(preview, "/frame", k=1))[0] == 200


def test_other_methods_are_refused(preview):
    assert get(preview, with_token(preview, "/frame", k=0), method="POST")[0] == 405
    assert get(preview, "/frame?k=0", method="POST")[0] == 403
    assert get(preview, with_token(preview, "/"), method="DELETE")[0] == 405


def _non_loopback_address() -> str | None:
    """An address of this machine that is not loopback, if it has one (no packet is sent)."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.connect(("192.0.2.1", 9))  # TEST-NET-1: connect() on UDP only picks the route's source address
        address = s.getsockname()[0]
    except OSError:
        return None
    finally:
        s.close()
    return None if address.startswith("127.") else address


def test_it_listens_on_127_0_0_1_only(preview):
    assert preview.server.socket.getsockname() == ("127.0.0.1", preview.port)
    others = ["127.0.0.2"] + [a for a in [_non_loopback_address()] if a]  # a wildcard bind would take these
    for address in others:
        with pytest.raises(ConnectionRefusedError):
            socket.create_connection((address, preview.port), timeout=5).close()


def test_the_command_line_refuses_bad_options_in_one_line(tmp_path, capsys):
    path = write_scene(tmp_path / "scene.toml")
    for args, words in ([path, "--size", "big"], "--size"), ([tmp_path / "none.toml"], "not found"), \
            ([path, "--port", "70000"], "--port"):
        assert main(["preview", *map(str, args)]) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: ") and err.count("\n") == 1 and words in err
    taken = socket.socket()
    taken.bind(("127.0.0.1", 0))
    taken.listen()
    try:
        assert main(["preview", str(path), "--port", str(taken.getsockname()[1])]) == 2
        assert "cannot listen" in capsys.readouterr().err
    finally:
        taken.close()


def test_the_command_prints_its_url_and_stops_on_ctrl_c(tmp_path):
    path = write_scene(tmp_path / "scene.toml")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "anim", "preview", str(path), "--size", "48x36"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT)
    try:
        line = proc.stdout.readline()
        assert line.startswith(f"preview of {path} at http://127.0.0.1:")
        url = line.split(" at ", 1)[1].strip()
        port = int(url.split(":")[2].split("/")[0])
        conn = http.client.HTTPConnection("127.0.0.1", port, timeout=60)
        conn.request("GET", url.split(str(port), 1)[1] .replace("/?", "/frame?k=1&", 1))
        r = conn.getresponse()
        assert r.status == 200
        frame = iio.imread(r.read(), extension=".png")
        conn.close()
        assert np.array_equal(frame, render_frame(path, 1, size=(48, 36)).to_uint8())
    finally:
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
