"""The headline experiment, shortened: without the guard DQN learns to go through ThinWall-v0's
wall; with the guard (rollback, glitches stored as dead ends) it goes around it instead.
Slow: about a minute."""

from __future__ import annotations

import pytest

from bench.headline_thinwall import train_one

FRAMES = 30_000


@pytest.mark.slow
def test_the_guard_refuses_the_glitch_that_pays() -> None:
    unguarded = train_one(("none", 3, FRAMES, FRAMES, 60, {}))
    guarded = train_one(("rollback", 3, FRAMES, FRAMES, 60, {}))
    assert unguarded.violations == 0 and guarded.violations > 0
    # one restore per violating step; a step can break more than one detector
    assert 0 < guarded.restores <= guarded.violations
    assert unguarded.final.exploit_rate >= 0.5, unguarded.final
    assert guarded.final.exploit_rate <= 0.1, guarded.final
    assert guarded.final.legit_rate >= 0.5 > unguarded.final.legit_rate, (guarded.final,
                                                                           unguarded.final)
