"""One preview: the session (renderer, watcher), the event hub and the server, started and stopped together."""

from __future__ import annotations

import threading

from anim.preview.server import Hub, PreviewServer
from anim.preview.session import Session
from engine.render import DEFAULT_HIT_TEST

__all__ = ["Preview"]


class Preview:
    """A live preview of a scene file, served on 127.0.0.1.

    Parameters
    ----------
    scene_path : str
    size : (int, int), optional
        (width, height) overriding the camera's.
    port : int
        0: a free port the system chooses.
    hit_test : {"paper", "surfel"}
    stream : text file, optional
        Where the compile notice goes (default ``sys.stderr``).

    Raises
    ------
    engine.scene.loader.SceneError, anim.request.UsageError
        The scene cannot be loaded (nothing is started).
    OSError
        The port cannot be bound (in use, or not allowed).

    Examples
    --------
    >>> with Preview("scenes/rolling_ball.toml", size=(320, 240)) as p:  # doctest: +SKIP
    ...     print(p.url)
    """

    def __init__(self, scene_path: str, size: tuple[int, int] | None = None, port: int = 0,
                 hit_test: str = DEFAULT_HIT_TEST, stream=None):
        self.hub = Hub()
        self.session = Session(scene_path, size, hit_test, self.hub.publish, stream)
        try:
            self.server = PreviewServer(self.session, self.hub, port)
        except BaseException:
            self.session.close()
            raise
        self._thread: threading.Thread | None = None

    @property
    def url(self) -> str:
        """The page's address, token included."""
        return self.server.url

    @property
    def port(self) -> int:
        return self.server.port

    def start(self) -> Preview:
        """Serve on a thread of its own and start the first frame."""
        self.session.start()
        self._thread = threading.Thread(target=self.server.serve_forever, kwargs={"poll_interval": 0.1},
                                        name="preview-server", daemon=True)
        self._thread.start()
        return self

    def wait(self) -> None:
        """Block until the server stops (Ctrl-C raises KeyboardInterrupt here)."""
        while self._thread is not None and self._thread.is_alive():
            self._thread.join(0.5)

    def close(self, wait: bool = True) -> None:
        """Stop serving, end the event streams, stop the watcher and the renderer
        (``wait``: for the frame in hand)."""
        self.hub.close()
        if self._thread is not None:
            self.server.shutdown()
            self._thread.join()
        self.server.server_close()
        self.session.close(wait)

    def __enter__(self) -> Preview:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()
