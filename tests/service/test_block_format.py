"""Block format versions: version 1 blocks (written before versions existed, int64 actions)
still open, version 2 holds float actions too, an unknown version is refused naming it; a run
written by simguard before the learner interface (tests/service/data/legacy_v1_run: Dueling
DQN on CartPole, capacity 200, block 100, 450 frames, made with the commit before bd62803)
reopens, verifies its version 1 digest, restores from its version 1 blocks and trains on."""

from __future__ import annotations

import json
import shutil
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
import safetensors.numpy

from service import Run
from service.errors import CorruptFile, InvalidValue
from service.replay import ReplayMemory
from service.storage import codec

LEGACY = Path(__file__).parent / "data" / "legacy_v1_run"
LEGACY_ID = "e819d4b96798"
LEGACY_DIGEST = "4b82812204006e7a4d43639f9486a751941386eeca7df7aca1c6f03fa24f630c"


def arrays(n: int, action: np.ndarray) -> dict[str, np.ndarray]:
    return {"obs": np.ones((n, 2), np.float32), "action": action,
            "reward": np.zeros(n, np.float32), "next_obs": np.ones((n, 2), np.float32),
            "terminated": np.zeros(n, np.bool_), "truncated": np.zeros(n, np.bool_),
            "frame": np.arange(n, dtype=np.int64), "episode": np.zeros(n, np.int64),
            "flagged": np.zeros(n, np.bool_)}


def header(data: bytes) -> dict[str, object]:
    raw = zlib.decompress(data)
    (n,) = struct.unpack("<Q", raw[:8])
    return json.loads(raw[8 : 8 + n])


def test_version_2_names_itself_and_its_action_dtype() -> None:
    data = codec.encode_block(arrays(3, np.zeros((3, 2), np.float32)))
    assert header(data)["__metadata__"] == {"format": "2", "action": "float32"}
    back = codec.decode_block(data, "b1")
    assert back["action"].dtype == np.float32 and back["action"].shape == (3, 2)


def test_version_1_block_without_a_format_opens() -> None:
    old = zlib.compress(safetensors.numpy.save(arrays(4, np.arange(4).reshape(4, 1))), level=1)
    back = codec.decode_block(old, "b1")
    assert back["action"].dtype == np.int64 and back["action"][:, 0].tolist() == [0, 1, 2, 3]


def test_unknown_version_is_refused_naming_it() -> None:
    data = zlib.compress(safetensors.numpy.save(arrays(2, np.zeros((2, 1), np.int64)),
                                                metadata={"format": "9"}))
    with pytest.raises(CorruptFile, match="b7: block format version 9 is unknown"):
        codec.decode_block(data, "b7")


def test_version_1_block_with_float_actions_is_corrupt() -> None:
    data = zlib.compress(safetensors.numpy.save(arrays(2, np.zeros((2, 1), np.float32))))
    with pytest.raises(CorruptFile, match="version 1 block holds int64 actions"):
        codec.decode_block(data, "b1")


def test_a_block_of_the_other_action_kind_is_not_written_into_the_memory() -> None:
    m = ReplayMemory(20, (2,), 2, 10, np.float32)
    with pytest.raises(InvalidValue, match="this replay memory stores float32 actions"):
        m.write(0, arrays(10, np.zeros((10, 2), np.int64)))


def test_a_run_written_before_versions_reopens_restores_and_trains(tmp_path: Path) -> None:
    data = tmp_path / "data"
    shutil.copytree(LEGACY, data)
    run = Run.open(data, LEGACY_ID)  # verifies the recorded (version 1) digest
    try:
        assert run.frame == 450 and run.digest() == LEGACY_DIGEST
        assert run.replay_frames() == list(range(250, 450))
        report = run.restore(120)  # back before the ring: version 1 blocks B_2..B_4 read
        assert report.checkpoint_frame == 100 and run.replay_frames() == list(range(0, 100))
        run.step(230)
        digest = run.digest()
    finally:
        run.close()
    run = Run.open(data, LEGACY_ID)  # its new checkpoints keep version 1 and new blocks v2
    try:
        assert run.digest() == digest and run.frame == 330
        blocks = run.storage.blocks
        assert header(run.storage.read_blob(blocks[3].file))["__metadata__"]["format"] == "2"
        run.restore(150, mode="paper")
        run.step(100)
    finally:
        run.close()
