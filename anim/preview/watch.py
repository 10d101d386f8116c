"""Watching the scene file and the files it names, by polling.

Polling, not a notification library (watchfiles and the like): the preview
watches a handful of files (the scene, its meshes, textures and environment
image), which a ``stat`` each every :data:`POLL` seconds costs next to
nothing; it works the same on every file system (network mounts and
containers included, where inotify events may never come) and for editors
that save by writing a new file and renaming it over the old one; and it
adds no dependency.  Its latency, half of :data:`POLL` on average, is small
against a frame's.

The scene file itself is compared by content when it is small (a TOML
file or a scene module, up to :data:`CONTENT_BYTES`): two saves within one
tick of the file system's clock (a few milliseconds on Linux) can leave the
same size and modification time.  A larger one (a ``.glb`` given as the
scene) and the files the scene names are compared by ``stat`` (size,
modification time, inode), as the engine's caches of meshes and images are
keyed (:mod:`engine.kinds.meshfile`).
"""

from __future__ import annotations

import os
import threading

__all__ = ["CONTENT_BYTES", "POLL", "Watcher", "file_stamp"]

#: Seconds between two looks at the files.
POLL = 0.01
#: A scene file up to this size is compared by content (read at every look), a larger one by its stamp.
CONTENT_BYTES = 256 * 1024


def file_stamp(path: str):
    """What tells a change of the file at ``path``: (size, mtime_ns, inode), or None if it is missing."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return (st.st_size, st.st_mtime_ns, st.st_ino)


def _content(path: str):
    """What tells a change of the scene file: its bytes if it is small, else its stamp."""
    stamp = file_stamp(path)
    if stamp is None or stamp[0] > CONTENT_BYTES:
        return stamp
    try:
        with open(path, "rb") as f:
            return f.read(CONTENT_BYTES + 1)
    except OSError:
        return None


class Watcher:
    """Calls ``on_change(paths)`` on a thread of its own when watched files change.

    Parameters
    ----------
    scene_path : str
        The scene file, compared by content (if small).
    on_change : callable
        Called with the set of the paths that changed (the scene file's
        included when it did); it runs on the watcher's thread, and the next
        look at the files waits for it.
    poll : float
        Seconds between looks.
    """

    def __init__(self, scene_path: str, on_change, poll: float = POLL):
        self.scene_path = os.path.abspath(scene_path)
        self.on_change = on_change
        self.poll = poll
        self._lock = threading.Lock()
        self._named: dict[str, object] = {}
        self._content = _content(self.scene_path)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="preview-watch", daemon=True)

    def watch(self, paths, stamps: dict | None = None) -> None:
        """Watch ``paths`` (the files the scene names) instead of the previous ones.

        ``stamps`` (path -> :func:`file_stamp`) are what the caller loaded;
        a path without one is stamped now.
        """
        stamps = stamps or {}
        with self._lock:
            self._named = {p: stamps[p] if p in stamps else file_stamp(p) for p in paths}

    def start(self) -> Watcher:
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join()

    def changes(self) -> set[str]:
        """The watched paths that changed since the last call (and remember them as seen)."""
        changed = set()
        content = _content(self.scene_path)
        if content != self._content:
            self._content = content
            changed.add(self.scene_path)
        with self._lock:
            for path, stamp in self._named.items():
                now = file_stamp(path)
                if now != stamp:
                    self._named[path] = now
                    changed.add(path)
        return changed

    def _run(self) -> None:
        while not self._stop.wait(self.poll):
            changed = self.changes()
            if changed:
                self.on_change(changed)
