"""The live preview in the browser: ``discrete-refraction preview SCENE`` (docs/preview.md).

One renderer stays alive (:mod:`anim.preview.session`); a page served on
127.0.0.1 (:mod:`anim.preview.server`, the page is ``page.html`` and
``page.js`` beside this file) shows its frames, scrubs and plays the
timeline, orbits the camera (:mod:`anim.preview.orbit`) and shows a
clicked pixel's refraction chain (:mod:`anim.preview.chain`); edits of the
scene file and of the files it names (:mod:`anim.preview.watch`) reach the
page as incremental frames, pushed by server-sent events.

Nothing is imported here, so that ``tools.inspect`` can use
:mod:`anim.preview.chain` without the server.
"""
