"""A small scene module for the command line's tests: an opaque cube turns
(an animator on ``rotate``) behind a glass ball; 4 frames at 8 fps."""

from engine.scene import Camera, Checker, Light, Material, Scene, Surface


def scene() -> Scene:
    return Scene(
        camera=Camera(eye=(0.0, 1.0, 4.0), look_at=(0.0, 0.45, 0.0), fov=50.0, width=48, height=36),
        surfaces=(
            Surface("floor", "rectangle", {"corner": (-4.0, 0.0, 4.0), "edge_u": (8.0, 0.0, 0.0),
                                           "edge_v": (0.0, 0.0, -8.0)}, (2, 2),
                    material=Material(shading="lambert", checker=Checker((16, 16), (0.1, 0.1, 0.1)))),
            Surface("cube", "box", {"center": (0.0, 0.5, -1.0), "size": (0.7, 0.7, 0.7)}, (2, 2),
                    pivot=(0.0, 0.5, -1.0), material=Material(color=(0.85, 0.15, 0.15)),
                    animators={"rotate": lambda t: (0.0, 90.0 * t, 0.0)}),
            Surface("ball", "sphere", {"center": (0.0, 0.5, 0.6), "radius": 0.45}, (20, 10),
                    material=Material(opacity=0.1, ior=1.5)),
        ),
        lights=(Light(direction=(-0.6, -1.0, -0.5)),),
        background=(0.3, 0.4, 0.6),
        fps=8.0,
        duration=0.5,
    )
