"""The capsule file: a violation capsule (detectors/capsule.py) as safetensors, `states` and
`actions` (float64) plus a JSON header (the window's frames, the state spec, the MuJoCo
version and the violations of its violating step). Not compressed: its doubles barely
compress, and the file is the API's download as it is. Numpy only (no torch): the API reads it.
"""

from __future__ import annotations

import json
import struct

import mujoco
import numpy as np
import safetensors.numpy

from detectors import Violation
from detectors.capsule import Capsule
from service.errors import CorruptFile

CAPSULE_FORMAT = 1


def encode_capsule(capsule: Capsule) -> bytes:
    meta = {"format": CAPSULE_FORMAT, "frame": capsule.frame, "at": capsule.at,
            "spec": capsule.spec, "complete": capsule.complete, "env_id": capsule.env_id,
            "mujoco": mujoco.__version__,
            "violations": [v.to_dict() for v in capsule.violations]}
    return safetensors.numpy.save({"states": np.ascontiguousarray(capsule.states),
                                   "actions": np.ascontiguousarray(capsule.actions)},
                                  metadata={"simguard_capsule": json.dumps(meta)})


def decode_capsule(data: bytes, name: str) -> Capsule:
    try:
        (header_len,) = struct.unpack("<Q", data[:8])
        header = json.loads(data[8 : 8 + header_len])
        meta = json.loads(header["__metadata__"]["simguard_capsule"])
        arrays = safetensors.numpy.load(data)
    except Exception as exc:  # any parse failure means the file is not what we wrote
        raise CorruptFile(name, f"not a valid capsule file: {exc}") from exc
    if meta.get("format") != CAPSULE_FORMAT:
        raise CorruptFile(name, f"capsule format version {meta.get('format')!r} is unknown "
                                f"(this simguard reads version {CAPSULE_FORMAT})")
    try:
        violations = tuple(Violation(v["detector"], int(v["frame"]), float(v["severity"]),
                                     v["message"], v["evidence"]) for v in meta["violations"])
        return Capsule(int(meta["frame"]), int(meta["at"]), int(meta["spec"]),
                       arrays["states"], arrays["actions"], violations,
                       bool(meta["complete"]), meta["env_id"])
    except (KeyError, TypeError, ValueError) as exc:
        raise CorruptFile(name, f"capsule header or arrays inconsistent: {exc}") from exc
