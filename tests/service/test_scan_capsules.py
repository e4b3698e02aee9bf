"""`simguard scan ENV --capsules DIR` on ThinWall-v0 (real MuJoCo): every violation's capsule is
written as a file that decodes and re-simulates bit for bit on a fresh env; a crossing's
window shows the ball on both sides of the wall."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import pytest

from detectors.capsule import resimulate
from scenes import THINWALL_ID
from scenes.thinwall import WALL_X
from service.cli import main
from service.storage.capsule_file import decode_capsule


def test_scan_writes_capsules_that_replay(tmp_path: Path) -> None:
    out = tmp_path / "capsules"
    assert main(["scan", THINWALL_ID, "--steps", "800", "--capsules", str(out)]) == 0
    files = sorted(out.iterdir())
    assert files, "800 random steps on ThinWall-v0 made no capsule"
    crossed = 0
    for f in files:
        c = decode_capsule(f.read_bytes(), str(f))
        assert c.env_id == THINWALL_ID and f.name == f"capsule-{c.frame:08d}.safetensors"
        assert resimulate(gym.make(THINWALL_ID), c) is None, f
        if any(v.detector == "tunnelling" for v in c.violations):
            x = c.states[:, 1]  # QPOS[0] follows TIME
            crossed += bool(min(x[c.at], x[c.at + 1]) < WALL_X < max(x[c.at], x[c.at + 1]))
    assert crossed >= 1


def test_capsule_file_replays_and_a_corrupt_one_is_named(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "capsules"
    assert main(["scan", THINWALL_ID, "--steps", "800", "--capsules", str(out)]) == 0
    first = sorted(out.iterdir())[0]
    capsys.readouterr()
    assert main(["capsule", "--file", str(first)]) == 0
    assert "identical bit for bit" in capsys.readouterr().out
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(first.read_bytes()[:-9])
    assert main(["capsule", "--file", str(bad)]) == 2
    assert str(bad) in capsys.readouterr().err
    assert main(["capsule", "run1", "3", "--file", str(first)]) == 2
    assert "either --file or RUN VIOLATION_ID" in capsys.readouterr().err
