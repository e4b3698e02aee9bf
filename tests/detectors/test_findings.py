import json
import math

import numpy as np
import pytest

from detectors import Violation


def test_violation_rejects_severity_not_above_one():
    with pytest.raises(ValueError, match="severity must be > 1.*0.5.*energy"):
        Violation("energy", 3, 0.5, "x")
    with pytest.raises(ValueError, match="severity"):
        Violation("energy", 3, math.nan, "x")


def test_violation_rejects_empty_detector():
    with pytest.raises(ValueError, match="detector"):
        Violation("", 0, 2.0, "x")


def test_to_dict_is_json_with_numpy_and_nonfinite_evidence():
    v = Violation("instability", 7, 1e300, "nan", {"qpos": np.array([1.0, np.nan]),
                                                  "n": np.int64(3), "inf": math.inf})
    text = json.dumps(v.to_dict(), allow_nan=False)
    back = json.loads(text)
    assert back["evidence"] == {"qpos": [1.0, "nan"], "n": 3, "inf": "inf"}
    assert back["frame"] == 7 and back["detector"] == "instability"


def test_round_trip_through_dict():
    v = Violation("penetration", 12, 2.5, "deep", {"depth_m": 0.2, "geoms": [0, 3]})
    assert Violation.from_dict(v.to_dict()) == v


def test_violation_is_immutable():
    v = Violation("energy", 1, 2.0, "m")
    with pytest.raises(AttributeError):
        v.frame = 2  # type: ignore[misc]
