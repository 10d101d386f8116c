"""The persistent store: insertion order never matters, work stays local."""

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from engine.camera import make_view
from engine.store.raster import backproject
from engine.scene import Surface
from engine.store.pointstore import PointBatch, Store
from engine.kinds.tessellate import tessellate

VIEW = make_view((0.0, 0.0, 0.0), (0.0, 0.0, -1.0), (0.0, 1.0, 0.0), 50.0, 48, 36)
SURFACES = [
    Surface("a", "sphere", {"center": (0.0, 0.0, -4.0), "radius": 1.0}, (24, 12)),
    Surface("b", "sphere", {"center": (0.5, 0.2, -5.0), "radius": 1.2}, (24, 12)),
    Surface("c", "box", {"center": (-0.6, -0.3, -3.5), "size": (1.0, 0.7, 0.9)}, (3, 3), rotate=(10, 20, 0)),
    Surface("d", "rectangle", {"corner": (-3.0, -2.0, -6.0), "edge_u": (6.0, 0.0, 0.0),
                               "edge_v": (0.0, 4.0, 0.0)}, (2, 2)),
    # coplanar with d: ties in z are broken by the surface id
    Surface("e", "rectangle", {"corner": (-1.0, -1.0, -6.0), "edge_u": (2.0, 0.0, 0.0),
                               "edge_v": (0.0, 2.0, 0.0)}, (2, 2)),
    Surface("f", "torus", {"center": (0.0, 0.0, -4.5), "axis": (0.3, 1.0, 0.0), "major": 1.0,
                           "minor": 0.3}, (24, 12)),
]
BATCHES = [backproject(VIEW, tessellate(s)) for s in SURFACES]
# the same surfaces moved: used by replace
MOVED = [backproject(VIEW, tessellate(replace(s, translate=(0.2, -0.1, 0.3))))
         for s in SURFACES]


def _fresh(state):
    st_ = Store(VIEW.store_width, VIEW.store_height)
    st_.build({sid: batch for sid, batch in state.items()})
    return st_


def _brute_digest(state):
    """The logical content computed without the store: sort all points by
    (pixel, z, surface, index) and hash the same fields."""
    import hashlib
    rows = []
    for sid, b in state.items():
        rows.append((b.pix, b.z, np.full(len(b), sid, np.int32), np.arange(len(b), dtype=np.int32),
                     b.pos, b.nrm, b.uv, b.flags, b.tri))
    cols = [np.concatenate(c) for c in zip(*rows)] if rows else None
    sha = hashlib.sha256()
    sha.update(np.int64([VIEW.store_width, VIEW.store_height]).tobytes())
    if cols is None:
        return sha.hexdigest()
    order = np.lexsort((cols[3], cols[2], cols[1], cols[0]))
    for c in cols:
        sha.update(np.ascontiguousarray(c[order]).tobytes())
    return sha.hexdigest()


ops = st.lists(st.tuples(st.sampled_from(["insert", "remove", "replace"]),
                         st.integers(0, len(SURFACES) - 1), st.booleans()), max_size=25)


@settings(max_examples=60, deadline=None)
@given(ops, st.permutations(range(len(SURFACES))))
def test_random_edits_equal_a_fresh_build(edits, order):
    store = Store(VIEW.store_width, VIEW.store_height, capacity=64)  # small: forces growth
    state = {}
    for op, sid, moved in edits:
        batch = (MOVED if moved else BATCHES)[sid]
        if op == "insert" and sid not in state:
            store.insert(sid, batch)
            state[sid] = batch
        elif op == "remove" and sid in state:
            store.remove(sid)
            del state[sid]
        elif op == "replace":
            store.replace(sid, batch)
            state[sid] = batch
    assert store.digest() == _fresh(state).digest() == _brute_digest(state)
    # and in another insertion order, one surface at a time
    other = Store(VIEW.store_width, VIEW.store_height, capacity=16)
    for sid in order:
        if sid in state:
            other.insert(sid, state[sid])
    assert other.digest() == store.digest()


def test_sequences_are_sorted_by_the_key():
    store = _fresh(dict(enumerate(BATCHES)))
    c = store.canonical()
    key = np.lexsort((c["idx"], c["sid"], c["z"], c["pix"]))
    assert np.array_equal(key, np.arange(key.size))
    assert c["z"].size == sum(len(b) for b in BATCHES)


def test_removal_touches_only_that_surfaces_sequences():
    small = 0
    store = _fresh({small: BATCHES[small], 3: BATCHES[3]})
    pixels = np.unique(BATCHES[small].pix)
    expect = int(store.seq_len[pixels].sum())  # entries in the sequences it sits in
    work_alone = store.remove(small)
    assert work_alone == expect
    # a scene with more surfaces elsewhere does not change the work of removing it
    far = Surface("far", "sphere", {"center": (-1.4, 0.9, -3.0), "radius": 0.3}, (16, 8))
    far_batch = backproject(VIEW, tessellate(far))
    assert not set(np.unique(far_batch.pix)) & set(pixels)
    store2 = _fresh({small: BATCHES[small], 3: BATCHES[3], 9: far_batch})
    assert store2.remove(small) == expect
    assert store2.insert(small, BATCHES[small]) == expect


def test_overflowing_pixels_grow_capacity_without_losing_points():
    store = Store(VIEW.store_width, VIEW.store_height, capacity=8)
    total = 0
    for k in range(12):  # twelve nested spheres: sequences of length 24
        s = Surface(f"s{k}", "sphere", {"center": (0.0, 0.0, -6.0), "radius": 0.3 + 0.2 * k}, (16, 8))
        b = backproject(VIEW, tessellate(s))
        store.insert(k, b)
        total += len(b)
    assert store.npoints == total
    assert store.stats()["max_sequence"] == 24
    assert int(store.seq_len.sum()) == total


def test_stats_report_points_bytes_and_histogram():
    store = _fresh(dict(enumerate(BATCHES)))
    s = store.stats()
    assert s["points"] == sum(len(b) for b in BATCHES)
    assert sum(s["sequence_histogram"]) == VIEW.store_width * VIEW.store_height
    assert sum(n * c for n, c in enumerate(s["sequence_histogram"])) == s["points"]
    assert s["bytes"] > s["points"] * s["bytes_per_point"] * 0.5


def test_inserting_twice_is_an_error():
    store = Store(VIEW.store_width, VIEW.store_height)
    store.insert(0, BATCHES[0])
    with pytest.raises(ValueError):
        store.insert(0, BATCHES[0])


def _line_batch(pix):
    pix = np.asarray(pix, np.int32)
    n = pix.size
    return PointBatch(pix, np.arange(n, dtype=np.float32), np.zeros((n, 3), np.float32),
                      np.zeros((n, 3), np.float32), np.zeros((n, 2), np.float32),
                      np.zeros(n, np.uint8), np.zeros(n, np.int32))


def test_insert_after_compaction_stays_inside_the_sequence_array():
    # Regression: the room made before compacting was computed with the old
    # capacities; compaction empties the capacity of empty pixels, so more of
    # them must move afterwards and the insert wrote past the end of seq.
    width = 1000
    store = Store(width, 1, capacity=16)
    store.build({0: _line_batch(np.arange(width))})
    store.remove(0)
    pix = np.concatenate([np.repeat(np.arange(width), 3), np.zeros(600, int)])
    store.insert(1, _line_batch(pix))
    assert store.tail <= store.seq.shape[0]
    assert int(store.seq_len.sum()) == pix.size
    assert store.seq_len[0] == 603 and np.all(store.seq_len[1:] == 3)
