"""Compile the trace kernels in a second process while this one back-projects.

With an empty numba cache, a first render spends most of its time compiling,
and the refraction trace's kernels (:func:`engine.trace._refract_kernels.trace_tiles`
and what it calls: the hit test, the march, the chain) are more than half
of it; they are compiled one after another (a caller is typed only once its
callees are compiled), on one core.  :func:`start` runs that compile in a
helper process (``python -m engine.jit.warmup``) on tiny arguments of exactly
the types the real trace passes (:func:`march_examples` first, then
:func:`trace_example`), so numba writes the kernels' cache entries while
this process compiles back-projection and builds the store; :func:`wait`
(:mod:`engine.jit._compiling`), called where a frame's trace starts
(:meth:`anim.driver.Driver.render`), waits for the helper, and the trace
then loads the kernels from the cache.  Before back-projection, this
process compiles the trace's other leaf kernels (:func:`leaf_examples`: the
shading, the environment, refraction), which the helper reaches only once
the march is compiled, and then loads; at the wait, while the helper still
runs, the depth pyramid's kernels (:func:`pyramid_examples`).

Nothing depends on the helper for correctness: if it fails, is slow to
start, or writes nothing (a read-only cache, other argument types), the
trace finds no cache entry and compiles in this process as it would have
without the helper; the compiled code is the same either way.  The helper
is started only when the cache holds no entry for the trace's types
(:func:`cached`), so a warm run starts nothing, and only with numba's
internals patched (:mod:`engine.jit.patches`: otherwise the cache cannot be
told, and this process compiles everything).

``discrete-refraction warm`` (:mod:`anim.cli`) fills the cache ahead of
any render instead, for container images and CI.
"""

from __future__ import annotations

import os
import subprocess
import sys

import numba
import numpy as np

from engine.jit import patches
from engine.jit._compiling import EVENT, TIMEOUT, cancel, pending, set_helper, wait, while_waiting

__all__ = ["EVENT", "TIMEOUT", "cached", "cancel", "compile_edits", "compile_leaves", "compile_pyramid", "compile_trace",
           "leaf_examples", "march_examples", "pending", "pyramid_examples", "start", "trace_example", "wait"]

_PRECISIONS = {"float32": np.float32, "float64": np.float64}


def trace_example(precision=np.float32, hit_test: str = "surfel") -> tuple:
    """Arguments of :func:`engine.trace._refract_kernels.trace_tiles` as
    :meth:`engine.trace.refract.Tracer.trace` passes them
    (:meth:`~engine.trace.refract.Tracer.kernel_arguments`), for a store of
    ``precision`` and hit test ``hit_test``, on a 1 x 1 image (and no tile
    to trace).

    The helper's cache entry is used only if every argument's numba type
    (dtype, ndim, layout, writability, the NamedTuple classes) is the real
    one: the tracer puts the call together as for a real trace, from an
    empty store, mesh pool and light stores and the shading tables of one
    default material, made as :class:`engine.render.Renderer` makes them.
    ``tests/engine/jit/test_warmup.py`` compares the types with a real render's.
    """
    from engine.camera import view_of
    from engine.scene import Camera, Material, Scene
    from engine.store.meshpool import MeshPool
    from engine.store.pointstore import Store
    from engine.trace.environment import environment_arrays
    from engine.trace.refract import Shading, StoreArrays, Tracer
    from engine.trace.shade import light_table, material_table
    from engine.trace.shadow import empty_arrays
    from engine.trace.texture import texture_arrays

    scene = Scene(camera=Camera(width=1, height=1), guard_band=0.0)
    view = view_of(scene.camera, scene.guard_band)
    store = StoreArrays.of(Store(view.store_width, view.store_height, capacity=1, precision=precision))
    materials = [Material()]
    shading = Shading(material_table(materials), np.zeros(1, np.int32), light_table(scene.lights),
                      float(scene.ambient), float(scene.ambient_ior), int(scene.max_depth),
                      *environment_arrays(scene), *texture_arrays(materials))
    lights = empty_arrays(len(scene.lights), len(materials), precision)
    return Tracer(view, hit_test).kernel_arguments(np.zeros(0, np.int64), store, MeshPool().table(), shading, lights)


def pyramid_examples(precision=np.float32, hit_test: str = "surfel") -> list:
    """``(dispatcher, arguments)`` of the depth pyramid's kernels
    (:func:`engine.trace._refract_kernels.tile_intervals` and
    ``group_intervals``) as the trace's update of the pyramid calls them,
    on no tile.

    Compiled by this process while it waits for the helper
    (:func:`start`): the first trace brings the pyramid up to date after the
    wait, and the helper does not compile these.
    """
    from engine.trace import _refract_kernels as RK

    _, store, pyramid, _, view, *_ = trace_example(precision, hit_test)
    none = np.zeros(0, np.int64)
    return [(RK.tile_intervals, (none, store, view, pyramid)), (RK.group_intervals, (none, pyramid))]


def leaf_examples(precision=np.float32, hit_test: str = "surfel") -> list:
    """``(dispatcher, arguments)`` of the trace's leaf kernels (compiled on
    their own, called by the kernels of the trace) as the trace calls them,
    but for the march's own (:func:`march_examples`).

    :func:`start` compiles these here while the helper compiles the march
    (the helper needs them only seconds later, and then loads them from the
    cache): the compile of the trace proper is a chain, each kernel typed
    after its callees, and this shortens the helper's part.  Arguments of
    other types would only make these compiles useless, not wrong;
    ``tests/engine/jit/test_warmup.py`` checks them against a real trace.
    """
    from engine.trace import _refract_kernels as RK
    from engine.trace import environment as E
    from engine.trace import shade as S
    from engine.trace._shadow_kernels import store_visibility

    _, store, pyramid, mesh, view, shading, opts, lights, _, _, reads, _ = trace_example(precision, hit_test)
    m = shading.mat_of[0]  # a material row as the kernels read it (int32)
    p = (0.0, 0.0, 0.0)
    # first what the march calls (in the helper it types them soon after it starts), then the
    # chain's refraction, environment and shading (reached once the march is compiled)
    return [(RK._clip, (0.0, 0.0, 1.0, 1.0, view.store_width, view.store_height)), (RK._dda_setup, (0, 0.5, 1.0)),
            (RK.refract, (0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 1.5, 1.0)),
            (E.environment_color, (shading.env_params, shading.env_image, 0.0, 0.0, 1.0)),
            (store_visibility, (lights, reads[0], 0, p, p)), (S.surface_color, (shading, m, 0.5, 0.5)),
            (S.shade, (shading.materials, shading.lights, shading.ambient, m, p, p, p, p, lights, reads[0]))]


def march_examples(precision=np.float32, hit_test: str = "surfel") -> list:
    """``(dispatcher, arguments)`` of the march (:func:`engine.trace._refract_kernels.march`)
    and of the hit test it calls, as the trace calls them.

    The helper compiles these first, then the trace: the march is the
    longest compile of the chain (hit test -> march -> trace_tiles, each
    typed after its callees), and ``trace_tiles`` would type the shading of
    the pixels' first points first, which this process compiles meanwhile
    (:func:`leaf_examples`): typed in both, it would compile twice.
    """
    from engine.trace import _refract_kernels as RK

    _, store, pyramid, mesh, view, shading, opts, _, _, _, reads, _ = trace_example(precision, hit_test)
    ray = RK.Ray(0.0, 0.0, 0.0, 0.0, 0.0, 1.0, np.int64(0), 1.0)
    examples = []
    if hit_test == "surfel":
        seg = RK.Segment(0.0, 0.0, 1.0, 0.0, 1.0, 1.0, 0.0, 0.5, view.s, opts.margin, 0.0, 1.0, opts.hit_test,
                         opts.kind)
        examples.append((RK.hit_surfel, (view, mesh, ray, seg, np.int64(0), (0.0, 0.0, 0.0), (0, 0), 1e300)))
    examples.append((RK.march, (store, pyramid, mesh, view, opts, ray, reads[0])))
    return examples


def _compile_examples(examples) -> None:
    """Compile (or load from the cache) ``(dispatcher, arguments)`` pairs, without running them.

    One that does not compile for its example (a signature changed) is
    skipped: the trace compiles what it needs anyway.
    """
    try:
        pairs = examples()
    except Exception:  # a warm-up never fails a render
        return
    for disp, args in pairs:
        try:
            disp.compile(tuple(numba.typeof(a) for a in args))
        except Exception:
            pass


def compile_leaves(precision=np.float32, hit_test: str = "surfel") -> None:
    """Compile (or load from the cache) :func:`leaf_examples`, without running them."""
    _compile_examples(lambda: leaf_examples(precision, hit_test))


def compile_pyramid(precision=np.float32, hit_test: str = "surfel") -> None:
    """Compile (or load from the cache) :func:`pyramid_examples`, without running them."""
    _compile_examples(lambda: pyramid_examples(precision, hit_test))


def compile_edits(precision=np.float32) -> None:
    """Compile (or load from the cache) the kernels of an incremental frame,
    which an animation needs from its second frame on: a surface's points
    removed from the store and inserted again (:class:`engine.store.pointstore.Store`),
    and the store tiles they touch marked (``Tracer.mark_pixels``), done
    here on a 2 x 2 store.  Never fails: the frame compiles what it needs."""
    try:
        from engine.trace import _refract_kernels as RK
        from engine.store.pointstore import PointBatch, Store

        n = 3
        batch = PointBatch(np.array([0, 3, 3], np.int32), np.array([1.0, 2.0, 1.5], precision),
                           np.zeros((n, 3), precision), np.zeros((n, 3), precision), np.zeros((n, 2), precision),
                           np.zeros(n, np.uint8), np.zeros(n, np.int32))
        store = Store(2, 2, capacity=16, precision=precision)
        store.insert(0, batch)
        RK.mark_tiles(store.pix[store.surfaces[0]], store.width, 1, np.zeros(1, bool))
        store.remove(0)
        store.insert(0, batch)
    except Exception:
        pass


def compile_outputs() -> None:
    """Compile (or load from the cache) the kernel of 8-bit outputs
    (:func:`engine.color.stored_integers`), which every image and video
    file written needs once the first frame is traced."""
    from engine.color import stored_integers

    stored_integers(np.zeros((1, 3), np.float32), "srgb", 0.0, 255, np.uint8)


def compile_trace(precision=np.float32, hit_test: str = "surfel") -> None:
    """Compile (or load from the cache) the trace kernels for these types."""
    from engine.trace import _refract_kernels as RK

    RK.trace_tiles(*trace_example(precision, hit_test))


def cached(precision=np.float32, hit_test: str = "surfel") -> bool | None:
    """Whether numba's disk cache holds :func:`~engine.trace._refract_kernels.trace_tiles`
    for these types (then nothing of the trace compiles); None if that
    cannot be told (:func:`engine.jit.patches.cache_holds`: then
    :func:`start` starts nothing)."""
    from engine.trace import _refract_kernels as RK

    try:
        args = trace_example(precision, hit_test)
    except Exception:  # a warm-up never fails a render
        return None
    return patches.cache_holds(RK.trace_tiles, args)


def start(precision=np.float32, hit_test: str = "surfel", animated: bool = False) -> bool:
    """Start compiling the trace kernels in a helper process, unless they are
    cached (or that cannot be told) or numba runs one thread; whether a
    helper was started.  Compiles :func:`leaf_examples` here meanwhile, and,
    while the first frame waits for the helper
    (:func:`engine.jit._compiling.while_waiting`), :func:`compile_pyramid`,
    :func:`compile_outputs` and for an ``animated`` render :func:`compile_edits`.

    The helper is ``sys.executable`` running this module, with this
    process's environment (so the same ``NUMBA_CACHE_DIR``) and this
    package's folder first on its path (a source tree or site-packages
    alike); it writes numba's cache and exits at once (``os._exit``: no
    teardown to wait for).  :func:`wait` waits for it.
    """
    # one thread for the render (--threads 1, one core): no core for a helper
    if pending() or numba.get_num_threads() < 2 or cached(precision, hit_test) is not False:
        return False
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    # os._exit: the render waits for the helper's exit, and the interpreter's teardown after the
    # cache is written (freeing numba's and LLVM's state) took 0.4-0.8 s of a cold still
    code = f"import os, sys; sys.path.insert(0, {root!r}); from engine.jit.warmup import main; os._exit(main())"
    try:
        set_helper(subprocess.Popen([sys.executable, "-c", code, np.dtype(precision).name, hit_test],
                                    stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                    stderr=subprocess.DEVNULL))
    except OSError:  # no helper: this process compiles, as without one
        return False
    while_waiting(lambda: compile_pyramid(precision, hit_test))
    while_waiting(compile_outputs)
    if animated:
        while_waiting(lambda: compile_edits(precision))
    compile_leaves(precision, hit_test)
    return True


def main(argv: list[str] | None = None) -> int:
    """The helper: ``python -m engine.jit.warmup [float32|float64] [surfel|paper]``."""
    argv = sys.argv[1:] if argv is None else argv
    precision = _PRECISIONS[argv[0]] if argv else np.float32
    hit_test = argv[1] if len(argv) > 1 else "surfel"
    _compile_examples(lambda: march_examples(precision, hit_test))
    compile_trace(precision, hit_test)
    return 0


if __name__ == "__main__":
    sys.exit(main())
