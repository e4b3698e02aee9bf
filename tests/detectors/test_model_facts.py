"""ModelFacts' soft-contact time constants against the solref MuJoCo itself gives a contact."""

from __future__ import annotations

import math

import mujoco
import pytest

from detectors.model_facts import ModelFacts

# (floor solref, ball solref): time constants, a stiffness given directly, and one of each
SOLREFS = [("0.02 1", "0.05 1"), ("0.02 1", "0.02 1"), ("-2500 -10", "0.05 1"),
           ("0.02 1", "-1000 -10"), ("-2500 -10", "-400 -10")]
HAS_SOLMIX_OPTION = hasattr(mujoco, "mjtSolMix")  # MuJoCo >= 4.2: option/solmix


def _scene(floor: str, ball: str, option: str) -> tuple[mujoco.MjModel, mujoco.MjData]:
    xml = f"""<mujoco><option timestep="0.002" {option}/><worldbody>
      <geom type="plane" size="1 1 .1" solref="{floor}"/>
      <body pos="0 0 0.09"><freejoint/><geom type="sphere" size=".1" solref="{ball}"/></body>
    </worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def _as_time_constant(solref0: float) -> float:
    return solref0 if solref0 > 0 else 1.0 / math.sqrt(-solref0)


def _rules() -> list[str]:
    return ['solmix="average"', 'solmix="series"'] if HAS_SOLMIX_OPTION else [""]


@pytest.mark.parametrize("option", _rules())
@pytest.mark.parametrize(("floor", "ball"), SOLREFS)
def test_contact_time_matches_mujoco_contact_solref(floor: str, ball: str, option: str) -> None:
    model, data = _scene(floor, ball, option)
    if data.ncon != 1:
        raise AssertionError(f"the scene should make one contact, made {data.ncon}")
    contact = data.contact[0]
    expected = max(_as_time_constant(float(contact.solref[0])), 2 * model.opt.timestep)
    facts = ModelFacts.from_model(model, frame_skip=1)
    g1, g2 = (int(g) for g in contact.geom)
    assert facts.contact_time[g1, g2] == pytest.approx(expected, rel=1e-9)
    assert facts.contact_time[g2, g1] == pytest.approx(expected, rel=1e-9)


@pytest.mark.skipif(not HAS_SOLMIX_OPTION, reason="option/solmix is MuJoCo >= 4.2")
def test_series_mixing_is_softer_than_average_for_unequal_geoms() -> None:
    average = ModelFacts.from_model(_scene("0.02 1", "0.05 1", 'solmix="average"')[0], 1)
    series = ModelFacts.from_model(_scene("0.02 1", "0.05 1", 'solmix="series"')[0], 1)
    assert series.contact_time[0, 1] > average.contact_time[0, 1]
