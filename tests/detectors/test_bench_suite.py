"""The benchmark runs end to end: a tiny plan here, the real --quick mode under -m slow."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from bench import detectors_bench as bench

TINY = bench.Plan(
    random_steps=30, zero_steps=10, trials=2, max_fault_step=10, sweep_scales=(0.1,),
    sweep_trials=1, wall_speeds=(1.0, 30.0), wall_shots=1, blowup_envs=("Hopper-v5",),
    blowup_factors=(5.0,), blowup_steps=20, overhead_envs=("Hopper-v5",), overhead_blocks=2,
    overhead_block_steps=10,
)


def test_tiny_plan_produces_every_section(capsys: pytest.CaptureFixture[str]) -> None:
    result = bench.run(TINY, seed=1, log=sys.stderr)
    m = result["metrics"]
    assert set(m["per_env"]) == set(bench.ENVS)
    assert sum(k["n"] for k in m["faults_by_kind"].values()) == len(result["trials"])
    assert m["faults_by_kind"]["teleport"]["n"] == 2 * 6  # the six envs with a floor and root
    assert m["faults_by_kind"]["kick"]["n"] == 2 * 11
    assert len(result["thin_wall"]) == 2 * 2 * 2
    assert m["overhead"]["Hopper-v5"]["trajectories_identical"]
    json.dumps(result, default=str)
    bench.print_table(result)
    assert "acceptance" in capsys.readouterr().out


def test_seed_zero_is_refused() -> None:
    with pytest.raises(SystemExit):
        bench.main(["--seed", "0"])


@pytest.mark.slow
def test_quick_mode(tmp_path: Path) -> None:
    out = tmp_path / "quick.json"
    assert bench.main(["--quick", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    assert result["plan"] == json.loads(json.dumps(bench.asdict(bench.QUICK)))
    assert result["wall_clock_s"] < 120
