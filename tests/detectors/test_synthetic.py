"""Each detector on hand-built snapshots: no MuJoCo involved."""

import math

import numpy as np

from detectors.energy import EnergyConfig, energy
from detectors.instability import NONFINITE_SEVERITY, InstabilityConfig, instability
from detectors.penetration import PenetrationConfig, penetration
from detectors.snapshot import snapshot_layout
from detectors.tunnelling import TunnellingConfig, tunnelling
from tests.detectors.helpers import make_snapshot


def _energy_cfg(tol=1.0, reset_tol=10.0, metered=False):
    # one actuator acting on qpos[0] with gear 2; flat = qpos qvel ctrl length force E E ...
    none_i, none_f = np.zeros(0, np.intp), np.zeros(0)
    cut = snapshot_layout(1, 1, 0, 1, 1, 0)
    return EnergyConfig(tol, reset_tol, metered, metered, cut[10], cut[5] + 1, slice(4, 5),
                        np.array([0]), np.array([2.0]), none_i, none_i, none_f, none_f, none_f)


def test_metered_work_replaces_the_end_of_step_estimate():
    """A servo's force changed within the step: the estimate from end-of-step force is off,
    the work metered over the substeps is what the actuator did."""
    cfg = _energy_cfg(metered=True)
    prev = make_snapshot(qpos=[0.0], length=[0.0], force=[5.0], energy=1.0)
    # estimate: 5 N * 2 * 0.3 = 3 J < 8 J gained; metered: the servo did 7.5 J
    cur = make_snapshot(qpos=[0.3], length=[0.6], force=[5.0], energy=9.0, work=7.5)
    assert energy(prev, cur, None, cfg) == []
    (v,) = energy(prev, cur._replace(flat=np.where(np.isnan(cur.flat), 0, cur.flat)),
                  None, _energy_cfg(metered=False))
    assert math.isclose(v.evidence["residual_j"], 5.0)


def test_constraint_work_far_beyond_the_step_is_reported():
    """A kick spun a light finger so fast that its limit did 5,000 J of work while the energy
    moved 20 J: the balance says nothing then, and that is itself the finding."""
    cfg = _energy_cfg(metered=True)
    prev = make_snapshot(qpos=[0.0], length=[0.0], force=[0.0], energy=5.0)
    cur = make_snapshot(qpos=[0.0], length=[0.0], force=[0.0], energy=25.0, work=5000.0)
    flat = cur.flat.copy()
    flat[cur.layout[10] + 1] = 5000.0  # all of it the constraints'
    flat[cur.layout[5] + 1] = 20.0  # kinetic energy at the end
    (v,) = energy(prev, cur._replace(flat=flat), None, cfg)
    assert v.evidence["constraint_work_j"] == 5000.0 and v.severity > 1.0
    flat[cur.layout[10] + 1] = 100.0  # within ten times what the step holds: balance decides
    flat[cur.layout[10]] = 100.0
    assert energy(prev, cur._replace(flat=flat), None, cfg) == []


def test_unmetered_step_falls_back_to_the_estimate():
    """MuJoCo stepped behind the meter's back (work NaN): the estimate decides."""
    cfg = _energy_cfg(metered=True)
    prev = make_snapshot(qpos=[0.0], length=[0.0], force=[5.0], energy=1.0)
    cur = make_snapshot(qpos=[0.3], length=[0.6], force=[5.0], energy=9.0)
    (v,) = energy(prev, cur, None, cfg)
    assert math.isclose(v.evidence["actuator_work_j"], 3.0)


def test_energy_gain_matching_actuator_work_is_clean():
    cfg = _energy_cfg()
    prev = make_snapshot(qpos=[0.0], qvel=[0.0], length=[0.0], force=[5.0], energy=1.0)
    # work = 5 N * gear 2 * 0.3 m = 3 J, energy rose 3.5 J: residual 0.5 <= 1
    cur = make_snapshot(qpos=[0.3], qvel=[0.0], length=[0.6], force=[5.0], energy=4.5)
    assert energy(prev, cur, None, cfg) == []


def test_energy_from_nowhere_is_flagged_with_values():
    cfg = _energy_cfg()
    prev = make_snapshot(qpos=[0.0], length=[0.0], force=[5.0], energy=1.0)
    cur = make_snapshot(qpos=[0.3], length=[0.6], force=[5.0], energy=9.0)
    (v,) = energy(prev, cur, None, cfg)
    assert v.detector == "energy"
    assert math.isclose(v.evidence["residual_j"], 5.0)
    assert math.isclose(v.severity, 5.0)
    assert "residual +5.000 J" in v.message


def test_energy_released_by_a_soft_joint_limit_is_credited():
    """qpos[0] limited to [-1, 1]: the limit pushes the joint back out with 4 N over 0.5."""
    cut = snapshot_layout(1, 1, 0, 1, 1, 0)
    cfg = EnergyConfig(1.0, 10.0, False, False, cut[10], cut[5] + 1, slice(cut[4], cut[5]),
                       np.array([0]), np.array([1.0]), np.array([0]), np.array([cut[9]]),
                       np.array([-1.0]), np.array([1.0]), np.array([0.04]))
    prev = make_snapshot(qpos=[1.01], length=[0.0], force=[0.0], energy=1.0)
    cur = make_snapshot(qpos=[0.51], length=[0.0], force=[0.0], energy=3.0)
    assert energy(prev, cur, None, cfg) != []  # no constraint force recorded: flagged
    flat = cur.flat.copy()
    flat[cut[9]] = -4.0  # the limit's generalized force: 4 N pushing back into range
    released = cur._replace(flat=flat)
    assert energy(prev, released, None, cfg) == []


def test_energy_loss_is_never_flagged():
    cfg = _energy_cfg()
    prev = make_snapshot(energy=100.0, length=[0.0], force=[0.0])
    cur = make_snapshot(energy=1.0, length=[0.0], force=[0.0])
    assert energy(prev, cur, None, cfg) == []


def test_energy_after_reset_uses_reset_tolerance():
    cfg = _energy_cfg(tol=1.0, reset_tol=10.0)
    prev = make_snapshot(energy=0.0, length=[0.0], force=[0.0], after_reset=True)
    cur = make_snapshot(energy=5.0, length=[0.0], force=[0.0])
    assert energy(prev, cur, None, cfg) == []
    cur = make_snapshot(energy=12.0, length=[0.0], force=[0.0])
    (v,) = energy(prev, cur, None, cfg)
    assert v.evidence["after_reset"] is True and math.isclose(v.severity, 1.2)


def _instability_cfg(nq=1, nv=1, nu=0, limit=10.0):
    weight = np.full(nq + nv + nu, 1e-16)
    weight[nq:nq + nv] = 1.0 / limit**2
    return InstabilityConfig(1e8, 1e16, slice(0, nq + nv + nu), weight,
                             np.full(nv, limit), 0.01, 0.001)


def test_instability_clean_state():
    cfg = _instability_cfg()
    prev = make_snapshot(time=0.0)
    cur = make_snapshot(time=0.01, qpos=[1.0], qvel=[5.0])
    assert instability(prev, cur, np.zeros(2), cfg, np.ones(3), 1.0) == []


def test_instability_nan_in_state_action_observation_reward():
    cfg = _instability_cfg()
    prev = make_snapshot(time=0.0)
    cur = make_snapshot(time=0.01, qpos=[math.nan], qvel=[0.0])
    found = instability(prev, cur, np.array([math.nan]), cfg, np.array([math.inf]), math.nan)
    kinds = [v.evidence["kind"] for v in found]
    assert kinds == ["state", "action", "observation", "reward"]
    assert found[0].evidence["where"] == {"qpos": [0]}
    assert all(v.severity == NONFINITE_SEVERITY for v in found)


def test_instability_huge_but_finite_state():
    cfg = _instability_cfg()
    cur = make_snapshot(time=0.01, qpos=[3e14], qvel=[0.0])
    (v,) = instability(make_snapshot(time=0.0), cur, None, cfg)
    assert v.evidence["kind"] == "state" and math.isclose(v.severity, 3e6)


def test_instability_velocity_beyond_limit():
    cfg = _instability_cfg(limit=10.0)
    cur = make_snapshot(time=0.01, qvel=[25.0])
    (v,) = instability(make_snapshot(time=0.0), cur, None, cfg)
    assert v.evidence["kind"] == "velocity" and v.evidence["dof"] == 0
    assert math.isclose(v.severity, 2.5)


def test_instability_silent_reset_seen_in_time_and_counters():
    cfg = _instability_cfg()
    prev = make_snapshot(time=1.50)
    cur = make_snapshot(time=0.004, warnings=(0, 0, 0, 0, 1, 0, 0, 0))
    found = instability(prev, cur, None, cfg)
    assert [v.evidence["kind"] for v in found] == ["auto_reset", "warning"]
    assert found[1].evidence["warnings"] == {"BADQVEL": 1}


def _two_geom_penetration_cfg(threshold=0.01):
    thr = np.array([[threshold, threshold], [threshold, threshold]])
    return PenetrationConfig(thr, threshold, np.ones((2, 2), np.int8), ("floor", "foot"))


def test_penetration_within_threshold_is_clean():
    cfg = _two_geom_penetration_cfg()
    cur = make_snapshot(contact_depth=[0.004, 0.009], contact_geom=[[0, 1], [0, 1]])
    assert penetration(None, cur, None, cfg) == []


def test_penetration_reports_deepest_contact():
    cfg = _two_geom_penetration_cfg()
    cur = make_snapshot(contact_depth=[0.004, 0.03, 0.02], contact_geom=[[0, 1]] * 3)
    (v,) = penetration(None, cur, None, cfg)
    assert math.isclose(v.severity, 3.0)
    assert v.evidence["contacts_over"] == 2 and v.evidence["geom_labels"] == ["floor", "foot"]


class SlabRays:
    """Geom 1 is a wall occupying -0.005 <= x <= 0.005 in its own frame."""

    def crosses(self, geom, start, end):
        lo, hi = -0.005, 0.005
        x0, x1 = start[0], end[0]
        if geom != 1 or x0 == x1 or lo < x0 < hi:
            return -1.0
        for face in (lo, hi) if x1 > x0 else (hi, lo):
            t = (face - x0) / (x1 - x0)
            if 0 <= t <= 1:
                return t
        return -1.0

    def depth_inside(self, geom, point):
        return 0.005 - abs(point[0]) if geom == 1 else 0.0


WALL_AT = 0.3


def _ball_tunnelling_cfg():
    # geoms: ball (0, on body 1, movable, r 2 cm), wall (1, on the world body, 5 mm thick)
    jump_sq = np.array([0.01**2, np.inf])
    cut = snapshot_layout(1, 1, 0, 0, 2, 2)
    thick = np.array([0.02, 0.005])
    candidate = np.array([[False, True], [False, False]])
    passing = 0.5 * thick
    enter = np.where(candidate, thick[:, None] + passing[None, :], np.inf)
    return TunnellingConfig(jump_sq, np.repeat(1 / jump_sq, 3), slice(cut[7], cut[8]),
                            slice(cut[8], cut[9]), 0.01, 0.0225, thick, enter, passing,
                            np.array([True, False]), candidate, np.array([0, 1, 1]),
                            np.array([1]), ("ball", "wall"), np.array([0.02, 0.71]),
                            np.zeros((2, 3)),
                            np.array([[0.02, 0.02, 0.02], [0.005, 0.5, 0.5]]))


def _ball_at(x, frame=1, depth=()):
    return make_snapshot(frame=frame, qpos=[x], qvel=[0.0],
                         body_pos=[[0.0, 0.0, 0.0], [x, 0.0, 0.0]],
                         geom_pos=[[x, 0.0, 0.0], [WALL_AT, 0.0, 0.0]],
                         contact_depth=depth, contact_geom=[[0, 1]] * len(depth))


def test_tunnelling_flags_a_jump_through_the_wall():
    (v,) = tunnelling(_ball_at(0.25), _ball_at(0.36), None, _ball_tunnelling_cfg(), SlabRays())
    assert v.detector == "tunnelling" and v.evidence["geom_label"] == "ball"
    assert v.evidence["other_label"] == "wall"
    assert math.isclose(v.evidence["fraction"], (0.295 - 0.25) / 0.11)


def test_tunnelling_flags_a_slow_sink_into_the_wall_from_a_stale_contact():
    """The ball's centre enters the wall with a small step; MuJoCo's contact list, a substep
    old, shows 19 mm, under the 22.5 mm at which its centre would be halfway in: the step's
    move makes up for it."""
    found = tunnelling(_ball_at(0.2942), _ball_at(0.299, depth=[0.0192]), None,
                       _ball_tunnelling_cfg(), SlabRays())
    assert [v.detector for v in found] == ["tunnelling"]
    assert found[0].evidence["past_surface_m"] >= found[0].evidence["pass_depth_m"]


def test_tunnelling_ignores_a_graze_into_the_surface():
    """The centre ends 0.5 mm inside the wall's surface: not halfway to its core."""
    assert tunnelling(_ball_at(0.2942), _ball_at(0.2955, depth=[0.0205]), None,
                      _ball_tunnelling_cfg(), SlabRays()) == []


def test_tunnelling_flags_a_centre_creeping_deep_into_the_wall():
    """Already inside, moving 1 mm a step: no surface crossed in this step, but the centre
    now sits 4 mm deep in a 5 mm half-thickness wall."""
    found = tunnelling(_ball_at(0.298), _ball_at(0.299, depth=[0.024]), None,
                       _ball_tunnelling_cfg(), SlabRays())
    assert [v.detector for v in found] == ["tunnelling"]
    assert math.isclose(found[0].evidence["past_surface_m"], 0.004, rel_tol=1e-6)


def test_tunnelling_uses_motion_relative_to_the_other_geom():
    """A wall that moves along with the ball is never crossed."""
    cfg = _ball_tunnelling_cfg()
    prev = _ball_at(0.25)
    moving = make_snapshot(qpos=[0.36], qvel=[0.0], body_pos=[[0, 0, 0], [0.36, 0, 0]],
                           geom_pos=[[0.36, 0, 0], [WALL_AT + 0.11, 0, 0]])
    assert tunnelling(prev, moving, None, cfg, SlabRays()) == []


def test_tunnelling_ignores_slow_motion_and_motion_that_misses():
    cfg = _ball_tunnelling_cfg()
    for a, b in ((0.25, 0.255), (0.10, 0.25)):
        assert tunnelling(_ball_at(a), _ball_at(b), None, cfg, SlabRays()) == []


def test_tunnelling_prefilter_skips_rays_when_nothing_moved_far():
    class Exploding:
        def crosses(self, *args):
            raise AssertionError("a ray was cast although nothing moved far")

        depth_inside = crosses

    assert tunnelling(_ball_at(0.25), _ball_at(0.252), None, _ball_tunnelling_cfg(),
                      Exploding()) == []
