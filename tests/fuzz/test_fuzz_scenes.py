"""Fuzzing the scene boundary (docs/scene-format.md: every mistake is a SceneError,
named, before any rendering starts).

Random documents (tests/fuzz/scene_docs.py: valid ones, and valid ones with
junk values, missing and unknown keys) go through
:func:`engine.scene.loader.scene_from_dict`, and through a TOML file and
:func:`engine.scene.loader.load_scene`.  Properties:

- the only exception is SceneError, with a one-line message naming the file
  (every character printable);
- the file and the dict give the same scene or the same message;
- every scene that loads renders (32 x 24, first and last frame) to a finite
  image, unless its memory estimate is too large for a test.

The default run is bounded (``max_examples`` below); ``-m slow`` runs 2000
examples of each.  ``--hypothesis-show-statistics`` shows how many documents
were valid.
"""

import tomllib
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings

from anim.driver import Driver
from engine.store.budget import estimate_memory
from engine.scene.loader import SceneError, load_scene, scene_from_dict
from scene_docs import extreme_docs, scene_docs, to_toml, valid_docs



SOURCE = "fuzz.toml"
#: Scenes estimated above this are not rendered (a test must not swap).
RENDER_BUDGET = 64 << 20
_HEALTH = [HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much,
           HealthCheck.function_scoped_fixture]
QUICK = settings(max_examples=120, deadline=None, suppress_health_check=_HEALTH)
LONG = settings(max_examples=2000, deadline=None, suppress_health_check=_HEALTH)


def load_or_error(doc, **kw):
    """(scene, None) or (None, message); any other exception fails the test."""
    try:
        return scene_from_dict(doc, source=SOURCE, **kw), None
    except SceneError as exc:
        message = str(exc)
    assert message.startswith(SOURCE + ": "), message
    assert message.isprintable(), f"not one printable line: {message!r}"
    return None, message


def render_tiny(scene):
    """Frames 0 and last at 32 x 24, max_depth <= 4: finite images."""
    scene = replace(scene.with_size(32, 24), max_depth=min(scene.max_depth, 4))
    driver = Driver(scene)
    for k in sorted({0, scene.frame_count - 1}):
        estimate = estimate_memory(driver.state(k))
        assert estimate.total > 0 and estimate.points >= 0
        if estimate.total > RENDER_BUDGET:
            event("valid, too large to render")
            continue
        image, _ = driver.render(k)
        assert image.shape == (24, 32, 3) and image.dtype == np.float32
        assert np.isfinite(image).all(), f"frame {k} has NaN or inf"
    event("valid, rendered")


def check_doc(doc):
    scene, message = load_or_error(doc)
    if scene is None:
        event("SceneError")
        return
    render_tiny(scene)


def check_file(doc, folder):
    path = folder / SOURCE
    path.write_text(to_toml(doc), encoding="utf-8")
    assert tomllib.loads(path.read_text(encoding="utf-8")).keys() == doc.keys()
    expected, message = load_or_error(doc, base_dir=folder)
    try:
        scene = load_scene(path)
    except SceneError as exc:
        assert str(exc) == message
        return
    assert message is None
    assert replace(scene, source=SOURCE) == expected


@QUICK
@given(scene_docs(allow_none=True))
def test_documents_load_or_fail_with_a_scene_error(doc):
    check_doc(doc)


@QUICK
@given(valid_docs())
def test_valid_documents_render(doc):
    check_doc(doc)


@QUICK
@given(extreme_docs())
def test_extreme_numbers_load_or_fail_and_render(doc):
    check_doc(doc)


@settings(QUICK, max_examples=60)
@given(scene_docs())
def test_files_load_like_documents(tmp_path, doc):
    check_file(doc, tmp_path)


@pytest.mark.slow
@LONG
@given(scene_docs(allow_none=True, max_mutations=5))
def test_documents_long(doc):
    check_doc(doc)


@pytest.mark.slow
@LONG
@given(extreme_docs(max_changes=5))
def test_extreme_numbers_long(doc):
    check_doc(doc)


@pytest.mark.slow
@LONG
@given(scene_docs(max_mutations=5))
def test_files_long(tmp_path, doc):
    check_file(doc, tmp_path)
