"""Rendering a capsule offscreen: one picture per stored state, the violating step's result
framed in red, its contact points and forces drawn, the geoms its violations name in red.

Optional: it needs the `render` extra (pillow) and a GL backend for MuJoCo's renderer:
MUJOCO_GL=egl, which Debian's libegl1 and libgl1-mesa-dri make a software one on a machine
with no GPU. Training, storing and replaying never import this module; `unavailable()` says
why rendering cannot run here, and `render_to` raises RenderingUnavailable with that reason.
"""

from __future__ import annotations

import functools
import io
import os
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from detectors.capsule import Capsule
from service.capsule.replay import StoredCapsule
from service.envs import replay_env
from service.errors import InvalidValue, RenderingUnavailable

WIDTH, HEIGHT = 320, 240
FPS = 10
HIGHLIGHT = (1.0, 0.1, 0.1, 1.0)
OTHER = (1.0, 0.6, 0.0, 1.0)
BORDER = 4  # pixels of red around the violating step's frame


@functools.cache
def unavailable() -> str | None:
    """Why capsules cannot be rendered in this process, or None when they can."""
    try:
        import PIL.Image  # noqa: F401  (the render extra)
    except ImportError:
        return "the render extra is not installed (pip install 'simguard[render]': pillow)"
    backend = os.environ.get("MUJOCO_GL", "")
    if not backend and not os.environ.get("DISPLAY"):
        return ("MUJOCO_GL is not set and there is no display: start with MUJOCO_GL=egl "
                "(a software EGL needs Debian's libegl1 and libgl1-mesa-dri)")
    try:
        model = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='1'/>"
                                               "</worldbody></mujoco>")
        with mujoco.Renderer(model, 8, 8) as renderer:
            renderer.update_scene(mujoco.MjData(model))
            renderer.render()
    except Exception as exc:  # each GL backend fails in its own way; all mean: none here
        return f"MuJoCo's renderer (MUJOCO_GL={backend or 'default'}) failed: {exc}"
    return None


def _named_geoms(capsule: Capsule, ngeom: int) -> dict[int, tuple[float, ...]]:
    """{geom id: colour} of the geoms the violations' evidence names: the one that moved
    (`geom`) red, what it passed (`other`, tunnelling) orange."""
    colours: dict[int, tuple[float, ...]] = {}
    for v in capsule.violations:
        for key, colour in (("other", OTHER), ("geom", HIGHLIGHT)):
            g = v.evidence.get(key)
            if isinstance(g, int) and 0 <= g < ngeom:
                colours[g] = colour
    return colours


def render_frames(capsule: Capsule, model: mujoco.MjModel, width: int = WIDTH,
                  height: int = HEIGHT) -> list[NDArray[np.uint8]]:
    """One RGB image per state of `capsule` (model: the capsule's, e.g. a fresh env's)."""
    reason = unavailable()
    if reason is not None:
        raise RenderingUnavailable(reason)
    for g, colour in _named_geoms(capsule, model.ngeom).items():
        model.geom_rgba[g] = colour
    data = mujoco.MjData(model)
    camera = mujoco.MjvCamera()
    mujoco.mjv_defaultFreeCamera(model, camera)
    # scenes without lights of their own would be near black
    model.vis.headlight.ambient[:] = np.maximum(model.vis.headlight.ambient, 0.4)
    model.vis.headlight.diffuse[:] = np.maximum(model.vis.headlight.diffuse, 0.6)
    plain, contacts = mujoco.MjvOption(), mujoco.MjvOption()
    contacts.flags[mujoco.mjtVisFlag.mjVIS_CONTACTPOINT] = 1
    contacts.flags[mujoco.mjtVisFlag.mjVIS_CONTACTFORCE] = 1
    violating = capsule.at + 1  # the state after the violating step
    if model.nbody > 1:  # one camera for all frames, on the path of the body the violating
        # step moved fastest, close enough to see it (the model's own view is of everything)
        mujoco.mj_setState(model, data, capsule.states[violating], capsule.spec)
        mujoco.mj_forward(model, data)
        body = 1 + int(np.argmax(np.linalg.norm(data.cvel[1:, 3:], axis=1)))
        path = []
        for state in capsule.states:
            mujoco.mj_setState(model, data, state, capsule.spec)
            mujoco.mj_kinematics(model, data)
            path.append(data.xpos[body].copy())
        low, high = np.min(path, axis=0), np.max(path, axis=0)
        camera.lookat[:] = (low + high) / 2
        mujoco.mj_setState(model, data, capsule.states[violating], capsule.spec)
        mujoco.mj_kinematics(model, data)
        robot = float(np.max(np.ptp(data.xpos[1:], axis=0)))  # a whole robot in view
        camera.distance = max(0.3 * model.stat.extent, 1.6 * float(np.max(high - low)),
                              3.0 * robot)
        # a motion in the ground plane is seen from above (from the side a wall would hide
        # what passed it), one with height from the side
        span = high - low
        camera.elevation = -89.0 if span[2] <= 0.2 * max(span[0], span[1]) else -15.0
    frames = []
    with mujoco.Renderer(model, height, width) as renderer:
        for k, state in enumerate(capsule.states):
            mujoco.mj_setState(model, data, state, capsule.spec)
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera, contacts if k == violating else plain)
            image = renderer.render().copy()
            if k == violating:
                image[:BORDER], image[-BORDER:] = (255, 0, 0), (255, 0, 0)
                image[:, :BORDER], image[:, -BORDER:] = (255, 0, 0), (255, 0, 0)
            frames.append(image)
    return frames


def _model_of(stored: StoredCapsule) -> Any:
    env = replay_env(stored.config)
    model = env.unwrapped.model
    env.close()
    return model


def png(image: NDArray[np.uint8]) -> bytes:
    from PIL import Image

    out = io.BytesIO()
    Image.fromarray(image).save(out, format="PNG")
    return out.getvalue()


VIDEO_FORMATS = (".gif", ".mp4")


def _ffmpeg_writer() -> Any:
    """imageio-ffmpeg's frame writer (the render extra ships its ffmpeg binary), or None."""
    try:
        from imageio_ffmpeg import write_frames
    except ImportError:
        return None
    return write_frames


def check_output(out: Path) -> None:
    """InvalidValue unless `out` is something `render_to` writes; RenderingUnavailable when
    its encoder is missing here."""
    if out.suffix and out.suffix not in VIDEO_FORMATS:
        raise InvalidValue("render", str(out), "must end in .gif or .mp4, or name a "
                                               "directory of PNGs")
    if out.suffix == ".mp4" and _ffmpeg_writer() is None:
        raise RenderingUnavailable("an .mp4 needs imageio-ffmpeg (pip install "
                                   "'simguard[render]'); .gif and PNGs need only pillow")


def gif(frames: list[NDArray[np.uint8]]) -> bytes:
    """An animated GIF of `frames` at FPS, looping."""
    from PIL import Image

    first, *rest = [Image.fromarray(f) for f in frames]
    out = io.BytesIO()
    first.save(out, format="GIF", save_all=True, append_images=rest, duration=1000 // FPS,
               loop=0)
    return out.getvalue()


def mp4(frames: list[NDArray[np.uint8]], out: Path) -> None:
    """An H.264 MP4 of `frames` at FPS (yuv420p: plays in browsers and players)."""
    write_frames = _ffmpeg_writer()
    if write_frames is None:
        check_output(out)  # raises with the reason
    height, width = frames[0].shape[:2]
    writer = write_frames(str(out), (width, height), fps=FPS, codec="libx264",
                          pix_fmt_out="yuv420p", macro_block_size=8,
                          ffmpeg_log_level="error")
    writer.send(None)
    try:
        for f in frames:
            writer.send(np.ascontiguousarray(f))
    finally:
        writer.close()


def render_to(stored: StoredCapsule, out: Path) -> Path:
    """Render a run's stored capsule to `out` (see write_frames)."""
    check_output(out)
    return write_frames(stored.capsule, _model_of(stored), out)


def write_frames(capsule: Capsule, model: mujoco.MjModel, out: Path) -> Path:
    """Render to `out`: an animated GIF (`.gif`), an MP4 (`.mp4`) or a directory of PNGs
    (0000.png, ...)."""
    check_output(out)
    frames = render_frames(capsule, model)
    if out.suffix == ".gif":
        out.write_bytes(gif(frames))
        return out
    if out.suffix == ".mp4":
        mp4(frames, out)
        return out
    out.mkdir(parents=True, exist_ok=True)
    for k, f in enumerate(frames):
        (out / f"{k:04d}.png").write_bytes(png(f))
    return out
