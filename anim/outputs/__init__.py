"""The render's outputs: the sinks (:mod:`anim.outputs.sink`), video and
PNG writers (:mod:`anim.outputs.video`, :mod:`anim.outputs.pngio`)."""
