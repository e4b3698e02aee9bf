"""A ThinWall crossing's capsule rendered by `simguard capsule --render` (MUJOCO_GL=egl, in a
child process: the GL backend is chosen when mujoco is imported): the ball, drawn red, is
left of the wall (orange) up to the violating step and right of it after."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from scenes import THINWALL_ID
from service import Run
from service.storage.location import StoreLocation

Image = pytest.importorskip("PIL.Image", reason="rendering is the render extra (pillow)")
FAST = dict(on_violation="alert", learning_starts=10**6)
MARGIN = 8  # past the red frame drawn around the violating step


def _x(image: np.ndarray, red: bool) -> float:
    r, g, b = (image[MARGIN:-MARGIN, MARGIN:-MARGIN, i].astype(int) for i in range(3))
    # shaded and antialiased: by hue, not by exact colour (ball 1, 0.1, 0.1; wall 1, 0.6, 0)
    if red:
        mask = (r > 100) & (3 * g < r) & (3 * b < r)
    else:
        mask = (r > 100) & (5 * g > 2 * r) & (5 * g < 4 * r) & (3 * b < r)
    cols = np.nonzero(mask)[1]
    assert cols.size, f"no {'ball' if red else 'wall'} pixels"
    return float(cols.mean())


def _crossing(make_run: Callable[..., Run], tmp_path: Path) -> tuple[str, Path, int, int, int]:
    """(run id, data dir, violation id, at, steps) of a stored ThinWall crossing's capsule."""
    run = make_run(env_id=THINWALL_ID, seed=0, **FAST)
    run.step(600)
    run.close()
    data = tmp_path / "data"
    vid, at, steps = StoreLocation(data).store_rows().rows(
        "SELECT c.violation_id, c.at, c.steps FROM capsules c JOIN violations v ON "
        "v.id = c.violation_id WHERE v.detector='tunnelling' ORDER BY c.violation_id")[0]
    return run.id, data, vid, at, steps


def _render(run_id: str, data: Path, vid: int, out: Path) -> None:
    done = subprocess.run(
        [sys.executable, "-m", "service.cli", "capsule", run_id, str(vid), "--data-dir",
         str(data), "--render", str(out)], env={**os.environ, "MUJOCO_GL": "egl"},
        capture_output=True, text=True, timeout=300)
    if "rendering is not available" in done.stderr or "needs imageio-ffmpeg" in done.stderr:
        pytest.skip(done.stderr.strip())
    assert done.returncode == 0, done.stderr


def test_a_rendered_crossing_shows_the_ball_on_both_sides(
        make_run: Callable[..., Run], tmp_path: Path) -> None:
    run_id, data, vid, at, steps = _crossing(make_run, tmp_path)
    out = tmp_path / "frames"
    _render(run_id, data, vid, out)
    frames = [np.asarray(Image.open(out / f"{k:04d}.png").convert("RGB"))
              for k in range(steps + 1)]
    assert len(list(out.iterdir())) == steps + 1
    for k, image in enumerate(frames):
        ball, wall = _x(image, red=True), _x(image, red=False)
        assert (ball < wall) if k <= at else (ball > wall), (k, at, ball, wall)
    assert (frames[at + 1][:2] == (255, 0, 0)).all()  # the violating step's frame


def test_an_mp4_holds_every_state(make_run: Callable[..., Run], tmp_path: Path) -> None:
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg", reason="mp4: the render extra")
    run_id, data, vid, at, steps = _crossing(make_run, tmp_path)
    out = tmp_path / "crossing.mp4"
    _render(run_id, data, vid, out)
    assert out.read_bytes()[4:8] == b"ftyp"  # an ISO media file
    reader = imageio_ffmpeg.read_frames(str(out))
    meta = next(reader)
    frames = [np.frombuffer(f, np.uint8).reshape(240, 320, 3) for f in reader]
    assert tuple(meta["size"]) == (320, 240) and len(frames) == steps + 1
    # lossy, but the red frame around the violating step's state survives encoding
    edge = frames[at + 1][:2, 40:-40].astype(int)
    assert (edge[..., 0] > 180).all() and (edge[..., 1] < 80).all(), edge.mean(axis=(0, 1))
