"""The preview's HTTP server: the standard library's, with the security checks in front.

:class:`http.server.ThreadingHTTPServer` serves the page, its two assets,
the frames, the chains and one stream of server-sent events; the standard
library is enough for that (one user, a few requests a frame, on the
loopback interface), and server-sent events need no WebSocket library:
the page only listens, and its requests are plain ``fetch`` calls.

Every request passes, in this order (docs/preview.md "Security"):

1. **Host.** The ``Host`` header must be ``127.0.0.1:PORT`` or
   ``localhost:PORT``, else 403: a page on another site whose name an
   attacker re-points at 127.0.0.1 (DNS rebinding) sends its own name.
2. **Token.** The query must carry ``token=`` the random token printed in
   the URL (compared in constant time), else 403.
3. **Route.** The path must be one of :data:`ROUTES`, else 404.  Nothing
   of the request's path is ever joined to a file name: the assets are
   read from the package once, when the server starts.
4. **Values.** Query values are parsed and range-checked; a bad one gets
   400 with a one-line message, and the server stays up.

The server binds to 127.0.0.1 only.
"""

from __future__ import annotations

import hmac
import json
import math
import queue
import secrets
import sys
import threading
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from urllib.parse import parse_qsl

from anim.preview.orbit import DOLLY_RANGE, PITCH_RANGE, YAW_RANGE, Orbit
from anim.preview.session import BadRequest, Session

__all__ = ["ASSETS", "HOST", "Hub", "PreviewServer", "ROUTES"]

HOST = "127.0.0.1"
#: The page's files (package data), by the path they are served at.
ASSETS = {"/": ("page.html", "text/html; charset=utf-8"),
          "/page.js": ("page.js", "text/javascript; charset=utf-8"),
          "/page.css": ("page.css", "text/css; charset=utf-8")}
ROUTES = (*ASSETS, "/events", "/state", "/frame", "/chain")
#: Seconds between keep-alive comments on the event stream (a closed page is noticed then).
KEEPALIVE = 10.0
_CSP = ("default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
        "connect-src 'self'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'")
_COMMON_HEADERS = (("Cache-Control", "no-store"), ("X-Content-Type-Options", "nosniff"),
                   ("Referrer-Policy", "no-referrer"), ("X-Frame-Options", "DENY"))


class Hub:
    """Server-sent events to every open page: each subscriber has a queue of its own."""

    def __init__(self):
        self._lock = threading.Lock()
        self._queues: list[queue.Queue] = []
        self.closed = False

    def subscribe(self) -> queue.Queue:
        q = queue.Queue()
        with self._lock:
            if self.closed:
                q.put(None)
            self._queues.append(q)
        return q

    def unsubscribe(self, q: queue.Queue) -> None:
        with self._lock:
            if q in self._queues:
                self._queues.remove(q)

    def publish(self, event: str, data: dict) -> None:
        message = f"event: {event}\ndata: {json.dumps(data)}\n\n".encode()
        with self._lock:
            for q in self._queues:
                q.put(message)

    def close(self) -> None:
        """End every stream."""
        with self._lock:
            self.closed = True
            for q in self._queues:
                q.put(None)


class PreviewServer(ThreadingHTTPServer):
    """The HTTP server of one :class:`anim.preview.session.Session`, on 127.0.0.1.

    Parameters
    ----------
    session : Session
    hub : Hub
        The session publishes through it.
    port : int
        0 lets the system choose a free one.
    token : str, optional
        Default: 32 random bytes, URL-safe base64 (:func:`secrets.token_urlsafe`).
    """

    daemon_threads = True
    allow_reuse_address = False  # a port in use is an error, not shared

    def __init__(self, session: Session, hub: Hub, port: int = 0, token: str | None = None):
        self.session = session
        self.hub = hub
        self.token = token or secrets.token_urlsafe(32)
        self.assets = {path: (resources.files("anim.preview").joinpath(name).read_bytes(), kind)
                       for path, (name, kind) in ASSETS.items()}
        super().__init__((HOST, port), Handler)
        self.port = self.server_address[1]
        self.hosts = {f"127.0.0.1:{self.port}", f"localhost:{self.port}"}
        page, kind = self.assets["/"]
        self.assets["/"] = (page.replace(b"__TOKEN__", self.token.encode()), kind)

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}/?token={self.token}"


def _number(query: dict, name: str, default: float, bounds: tuple[float, float]) -> float:
    text = query.get(name)
    if text is None:
        return default
    try:
        value = float(text)
    except ValueError:
        raise BadRequest(f"{name} must be a number, got {text!r}") from None
    if not (math.isfinite(value) and bounds[0] <= value <= bounds[1]):
        raise BadRequest(f"{name} must be in {bounds[0]:g}..{bounds[1]:g}, got {text!r}")
    return value


def _integer(query: dict, name: str) -> int:
    text = query.get(name)
    if text is None:
        raise BadRequest(f"{name} is missing")
    try:
        return int(text, 10)
    except ValueError:
        raise BadRequest(f"{name} must be an integer, got {text!r}") from None


def _orbit(query: dict) -> Orbit:
    return Orbit(_number(query, "yaw", 0.0, YAW_RANGE), _number(query, "pitch", 0.0, PITCH_RANGE),
                 _number(query, "dolly", 1.0, DOLLY_RANGE))


class Handler(BaseHTTPRequestHandler):
    """One request: the checks of :mod:`anim.preview.server`, then its route."""

    server: PreviewServer
    server_version = "discrete-refraction-preview"
    sys_version = ""
    protocol_version = "HTTP/1.1"  # keep-alive: a frame's request does not open a connection
    timeout = 120  # seconds an idle kept-alive connection stays open

    def log_message(self, format, *args):  # noqa: A002  (the base class's name)
        pass  # a frame per step of a drag: no line each on the terminal

    # -- the checks ---------------------------------------------------------
    def _admit(self) -> tuple[str, dict] | None:
        """(path, query) of an admitted request; None once a refusal was sent."""
        hosts = self.headers.get_all("Host") or []
        if len(hosts) != 1 or hosts[0].strip().lower() not in self.server.hosts:
            self._send_text(HTTPStatus.FORBIDDEN, "forbidden: this preview answers only to "
                                                  f"http://127.0.0.1:{self.server.port}/")
            return None
        path, _, text = self.path.partition("?")
        try:
            pairs = parse_qsl(text, keep_blank_values=True, strict_parsing=bool(text),
                              max_num_fields=16)
        except ValueError:
            pairs = None
        query = dict(pairs or ())
        token = query.get("token", "")
        if not hmac.compare_digest(token.encode("utf-8", "replace"), self.server.token.encode()):
            self._send_text(HTTPStatus.FORBIDDEN, "forbidden: the URL's token is missing or wrong "
                                                  "(use the URL the preview printed)")
            return None
        if pairs is None or len(query) != len(pairs):
            self._send_text(HTTPStatus.BAD_REQUEST, "bad request: malformed or repeated query values")
            return None
        if path not in ROUTES:
            self._send_text(HTTPStatus.NOT_FOUND, f"not found: {path[:80]}")
            return None
        return path, query

    def do_GET(self):
        admitted = self._admit()
        if admitted is None:
            return
        path, query = admitted
        try:
            if path in self.server.assets:
                body, kind = self.server.assets[path]
                extra = (("Content-Security-Policy", _CSP),) if path == "/" else ()
                self._send(HTTPStatus.OK, body, kind, extra)
            elif path == "/events":
                self._events()
            elif path == "/state":
                self._send_json(self.server.session.state())
            elif path == "/frame":
                base = _integer(query, "base") if "base" in query else None
                png, info = self.server.session.frame(_integer(query, "k"), _orbit(query), base)
                self._send(HTTPStatus.OK, png, "image/png", (("X-Preview-Frame", json.dumps(info)),))
            elif path == "/chain":
                text = self.server.session.chain(_integer(query, "k"), _orbit(query),
                                                 _integer(query, "x"), _integer(query, "y"))
                self._send_text(HTTPStatus.OK, text)
        except BadRequest as exc:
            self._send_text(HTTPStatus.BAD_REQUEST, f"bad request: {exc}")
        except (BrokenPipeError, ConnectionResetError):
            pass  # the page went away
        except Exception as exc:  # noqa: BLE001  (reported; the server stays up)
            print(f"preview: {self.path.partition('?')[0]}: {type(exc).__name__}: {exc}", file=sys.stderr)
            try:
                self._send_text(HTTPStatus.INTERNAL_SERVER_ERROR, f"error: {type(exc).__name__}: {exc}")
            except OSError:
                pass

    def do_HEAD(self):
        admitted = self._admit()
        if admitted is not None:
            self._send_text(HTTPStatus.METHOD_NOT_ALLOWED, "use GET")

    def _not_allowed(self):
        if self._admit() is not None:
            self._send_text(HTTPStatus.METHOD_NOT_ALLOWED, "use GET")

    do_POST = do_PUT = do_DELETE = do_PATCH = do_OPTIONS = _not_allowed

    # -- the answers --------------------------------------------------------
    def _send(self, status: int, body: bytes, kind: str, extra=()) -> None:
        self.send_response(status)
        self.send_header("Content-Type", kind)
        self.send_header("Content-Length", str(len(body)))
        for name, value in (*_COMMON_HEADERS, *extra):
            self.send_header(name, value)
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def _send_text(self, status: int, text: str) -> None:
        self._send(status, (text + "\n").encode(), "text/plain; charset=utf-8")

    def _send_json(self, data: dict) -> None:
        self._send(HTTPStatus.OK, json.dumps(data).encode(), "application/json")

    def _events(self) -> None:
        """The event stream: the state first, then what the session publishes."""
        hub = self.server.hub
        q = hub.subscribe()
        try:
            self.send_response(HTTPStatus.OK)
            self.send_header("Content-Type", "text/event-stream")
            self.send_header("Connection", "close")  # the stream ends when the connection does
            for name, value in _COMMON_HEADERS:
                self.send_header(name, value)
            self.end_headers()
            self.wfile.write(b"retry: 500\n\n")
            self.wfile.write(f"event: state\ndata: {json.dumps(self.server.session.state())}\n\n".encode())
            self.wfile.flush()
            while True:
                try:
                    message = q.get(timeout=KEEPALIVE)
                except queue.Empty:
                    message = b": keep-alive\n\n"
                if message is None:
                    break
                self.wfile.write(message)
                self.wfile.flush()
        finally:
            hub.unsubscribe(q)
            self.close_connection = True
