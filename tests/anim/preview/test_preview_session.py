"""anim.preview.session: hot reload is an incremental frame that equals a fresh render of the edited file.

The reference for every frame is :func:`anim.render_frame` of the file as it
is on disk (a new driver and renderer, nothing shared with the session), so
the PNG the session serves must decode to exactly its 8-bit pixels.  The
edits go through the real path: the file is written, the watcher notices,
the session reloads and publishes.
"""

from __future__ import annotations

import base64
import io
import queue
from dataclasses import replace

import imageio.v3 as iio
import numpy as np
import pytest

from anim import load, render_frame
from anim.preview.chain import pixel_report
from anim.preview.orbit import Orbit
from anim.preview.session import BadRequest, Session, named_files
from engine.render import Renderer
from engine.scene.loader import SceneError

from preview_scenes import FRAMES, H, W, mesh_tables, wait_event, write_off, write_scene, write_texture

K = 3  # the frame the edits are made on (the ball is animated: its state at K is kept)


def decode(png: bytes) -> np.ndarray:
    return np.asarray(iio.imread(png, extension=".png"))


def fresh(path, k: int, orbit: Orbit = Orbit()) -> np.ndarray:
    """Frame k of the file as it is now, by a new renderer, as an 8-bit image."""
    scene = load(path)
    if not orbit.identity:
        scene = replace(scene, camera=orbit.apply(scene.camera))
    return render_frame(scene, k).to_uint8()


@pytest.fixture
def session(tmp_path):
    events = queue.Queue()
    path = write_scene(tmp_path / "scene.toml")
    s = Session(str(path), publish=lambda kind, data: events.put((kind, data)), stream=io.StringIO()).start()
    s.events, s.path = events, path
    yield s
    s.close()


def test_the_first_frames_equal_render_frame(session):
    png, info = session.frame(0)
    assert decode(png).shape == (H, W, 3)
    assert np.array_equal(decode(png), fresh(session.path, 0))
    png, info = session.frame(K)
    assert (info["frame"], info["frame_count"], info["version"]) == (K, FRAMES, 1)
    assert info["retessellated"] == ["ball"] and not info["rebuilt"]  # the timeline moved the ball only
    assert np.array_equal(decode(png), fresh(session.path, K))


def test_a_frame_against_a_recent_one_is_the_rectangle_that_differs(session):
    png0, first = session.frame(0)
    assert first["patch"] is None
    whole = decode(png0)
    for k in (1, 2):
        png, info = session.frame(k, base=first["id"] if k == 1 else info["id"])
        x, y, w, h = info["patch"]
        assert 0 < w * h < W * H  # the ball moved: part of the image
        whole[y:y + h, x:x + w] = decode(png)
        assert np.array_equal(whole, fresh(session.path, k))
    png, info = session.frame(3, base=10_000)  # not a frame of this session: all of it
    assert info["patch"] is None and np.array_equal(decode(png), fresh(session.path, 3))
    _, same = session.frame(3, base=info["id"])
    assert same["patch"] == [0, 0, 1, 1]  # nothing differs: one pixel


def test_an_edit_re_tessellates_only_the_surface_that_changed(session):
    png, before = session.frame(K)
    write_scene(session.path, x=1.5)
    info = wait_event(session.events, "frame")
    assert (info["version"], info["frame"]) == (2, K)
    assert info["retessellated"] == ["marker"] and not info["rebuilt"]
    assert info["points_removed"] > 0 and info["points_inserted"] > 0
    # the event carries the rectangle that differs from the frame the pages held
    assert info["base"] == before["id"]
    x, y, w, h = info["patch"]
    assert w * h < W * H / 4  # the marker is small
    whole = decode(png)
    whole[y:y + h, x:x + w] = decode(base64.b64decode(info["png"]))
    assert np.array_equal(whole, fresh(session.path, K))
    png, again = session.frame(K)
    assert again["version"] == 2 and again["retessellated"] == ["marker"]  # the frame on screen, not rendered again
    assert np.array_equal(decode(png), fresh(session.path, K))
    # the next timeline frame after the reload is incremental too, on the edited scene
    png, info = session.frame(K + 1)
    assert info["retessellated"] == ["ball"] and not info["rebuilt"]
    assert np.array_equal(decode(png), fresh(session.path, K + 1))


def test_a_material_edit_re_tessellates_nothing(session):
    session.frame(K)
    text = session.path.read_text(encoding="utf-8")
    session.path.write_text(text.replace("color = [0.2, 0.8, 0.3]", "color = [0.9, 0.1, 0.7]"), encoding="utf-8")
    info = wait_event(session.events, "frame")
    assert info["retessellated"] == [] and not info["rebuilt"]
    assert np.array_equal(decode(session.frame(K)[0]), fresh(session.path, K))


def test_a_broken_edit_keeps_the_last_frame_and_fixing_clears_it(session):
    good, _ = session.frame(K)
    session.path.write_text(session.path.read_text(encoding="utf-8").replace("radius = 0.6", "radius = -2"),
                            encoding="utf-8")
    state = wait_event(session.events, "state", where=lambda s: s["error"])
    with pytest.raises(SceneError) as loader:  # what the loader itself says of the file
        load(session.path)
    assert state["error"] == str(loader.value) and "\n" not in state["error"]
    assert state["version"] == 1
    png, info = session.frame(K)
    assert png == good and info["version"] == 1  # the last good scene goes on
    write_scene(session.path, x=1.2)
    state = wait_event(session.events, "state", where=lambda s: s["error"] is None)
    assert state["version"] == 2
    info = wait_event(session.events, "frame")
    assert info["retessellated"] == []  # the same scene as before the mistake
    assert np.array_equal(decode(session.frame(K)[0]), fresh(session.path, K))


def test_a_changed_mesh_file_re_tessellates_that_mesh_and_a_texture_rebuilds(tmp_path):
    write_off(tmp_path / "gem.off", 1.0)
    write_texture(tmp_path / "tex.png", seed=1)
    path = write_scene(tmp_path / "scene.toml", extra=mesh_tables())
    events = queue.Queue()
    with_files = Session(str(path), publish=lambda kind, data: events.put((kind, data)), stream=io.StringIO())
    assert set(named_files(with_files.scene)) == {str(tmp_path / "gem.off"), str(tmp_path / "tex.png")}
    with_files.start()
    try:
        with_files.frame(K)
        write_off(tmp_path / "gem.off", 1.4)
        info = wait_event(events, "frame")
        assert info["retessellated"] == ["gem"] and not info["rebuilt"]
        assert np.array_equal(decode(with_files.frame(K)[0]), fresh(path, K))
        write_texture(tmp_path / "tex.png", seed=2)
        info = wait_event(events, "frame")
        assert info["rebuilt"]  # the material tables compare textures by path: everything is built again
        assert np.array_equal(decode(with_files.frame(K)[0]), fresh(path, K))
    finally:
        with_files.close()


def test_a_changed_bin_beside_a_gltf_re_tessellates_its_mesh(tmp_path):
    """The files a .gltf reads are watched too (its .bin here): the edit reaches the page as
    the same frame a fresh render of the files on disk gives."""
    import os

    from scenes.gltf.make_gltf import Builder, box

    def gltf(folder, size):
        b = Builder()
        pos, nrm, uv, tris = box((size, size, size))
        b.add_node("box", mesh=b.add_mesh([b.primitive(pos, tris, normals=nrm, uv=uv)]))
        b.add_node("camera", camera=b.add_camera(0.8, W / H), translation=(0.0, 0.0, 3.0))
        return b.save(folder / "m.gltf", "bin")

    path = gltf(tmp_path, 0.8)
    (tmp_path / "small").mkdir()
    gltf(tmp_path / "small", 0.4)
    events = queue.Queue()
    s = Session(str(path), publish=lambda kind, data: events.put((kind, data)), stream=io.StringIO())
    assert str(tmp_path / "m.bin") in named_files(s.scene)
    s.start()
    try:
        before = decode(s.frame(0)[0])
        assert np.array_equal(before, fresh(path, 0))
        stamp = (tmp_path / "m.bin").stat().st_mtime_ns + 10**9  # an editor's write, a second later
        (tmp_path / "m.bin").write_bytes((tmp_path / "small" / "m.bin").read_bytes())
        os.utime(tmp_path / "m.bin", ns=(stamp, stamp))
        info = wait_event(events, "frame")
        assert info["retessellated"] == ["m/box/0"] and not info["rebuilt"]
        after = decode(s.frame(0)[0])
        assert np.array_equal(after, fresh(path, 0)) and not np.array_equal(after, before)
    finally:
        s.close()


def test_an_orbit_is_a_camera_change_and_the_identity_gives_the_scene_back(session):
    orbit = Orbit(yaw=25.0, pitch=12.0, dolly=1.3)
    png, info = session.frame(K, orbit)
    assert info["rebuilt"] and info["orbit"] == orbit._asdict()
    assert np.array_equal(decode(png), fresh(session.path, K, orbit))
    png, info = session.frame(K, Orbit())
    assert np.array_equal(decode(png), fresh(session.path, K))


def test_a_pixel_chain_is_the_inspectors_report_of_a_fresh_renderer(session):
    from anim.driver import Driver

    renderer = Renderer(Driver(load(session.path)).state(K))
    renderer.render()
    y, x = np.unravel_index(np.argmax(renderer.last_depth), renderer.last_depth.shape)  # through the ball
    x, y = int(x), int(y)
    colour, chain = renderer.trace_pixel(x, y)
    assert len(chain) >= 2 and chain[0].surface_id == "ball"
    text = session.chain(K, Orbit(), x, y)
    assert text == pixel_report(renderer, x, y, colour, chain)
    assert text.startswith(f"pixel ({x}, {y})") and f"chain of {len(chain)} point(s)" in text


@pytest.mark.parametrize("call", [
    lambda s: s.frame(FRAMES), lambda s: s.frame(-1), lambda s: s.chain(0, Orbit(), W, 0),
    lambda s: s.chain(0, Orbit(), 0, -1), lambda s: s.chain(FRAMES, Orbit(), 0, 0)])
def test_bad_values_raise_bad_request_and_the_session_goes_on(session, call):
    with pytest.raises(BadRequest):
        call(session)
    assert np.array_equal(decode(session.frame(1)[0]), fresh(session.path, 1))
