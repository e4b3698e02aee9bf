"""simguard.detectors: physics-plausibility checks for MuJoCo transitions.

A library of numpy, MuJoCo and gymnasium (and, for its hot path, the system C compiler if
there is one: detectors/native). `PhysicsGuard` wraps a gymnasium MuJoCo env and reports
`Violation` records in `info["violations"]` after every step.
"""

from detectors.findings import (
    DETECTOR_ORDER,
    ENERGY,
    INSTABILITY,
    PENETRATION,
    TUNNELLING,
    Violation,
)
from detectors.guard import (
    DetectorSuite,
    GuardConfig,
    GuardRecord,
    PhysicsGuard,
    RecordChecker,
)
from detectors.model_facts import ModelFacts
from detectors.profile import Profile, shipped_profile, shipped_profiles
from detectors.snapshot import Snapshot, SnapshotReader

__all__ = [
    "DETECTOR_ORDER", "ENERGY", "INSTABILITY", "PENETRATION", "TUNNELLING",
    "DetectorSuite", "GuardConfig", "GuardRecord", "ModelFacts", "PhysicsGuard", "Profile",
    "RecordChecker", "Snapshot", "SnapshotReader", "Violation", "shipped_profile",
    "shipped_profiles",
]
