"""A Run sets the process's torch threads (default 1), whatever torch started with; in a
fresh process, since the count is process-wide. The daemon's automatic count: an equal share
of the cores, at most two, taken only by the native actor-critic update."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from service.errors import InvalidValue
from service.torch_threads import AutoThreads, set_torch_threads, thread_budget

ROOT = Path(__file__).resolve().parents[2]
PROBE = """
import json, sys, torch
sys.path.insert(0, "tests/service")
from service_support import small_config
from service import Run
torch.set_num_threads(3)  # as torch starts on a 3-core machine
seen = {}
with Run.create(small_config(), sys.argv[1]) as run:
    seen["create"] = torch.get_num_threads()
    run_id = run.id
torch.set_num_threads(3)
with Run.open(sys.argv[1], run_id, torch_threads=2) as run:
    seen["open_2"] = torch.get_num_threads()
with Run.open(sys.argv[1], run_id) as run:
    seen["open"] = torch.get_num_threads()
print(json.dumps(seen))
"""


def test_a_run_sets_torch_threads_default_one(tmp_path: Path) -> None:
    out = subprocess.run([sys.executable, "-c", PROBE, str(tmp_path / "data")], cwd=ROOT,
                         capture_output=True, text=True, timeout=120, check=True)
    assert json.loads(out.stdout.splitlines()[-1]) == {"create": 1, "open_2": 2, "open": 1}


@pytest.mark.parametrize("n", [0, -1, 1.5, True])
def test_a_bad_thread_count_is_refused(n: object) -> None:
    with pytest.raises(InvalidValue, match="torch_threads"):
        set_torch_threads(n)  # type: ignore[arg-type]


@pytest.mark.parametrize(("cpus", "training", "budget"), [
    (2, 1, 2), (2, 2, 1), (2, 3, 1), (1, 1, 1), (8, 1, 2), (8, 3, 2), (8, 5, 1), (1.5, 1, 1),
    (4, 0, 2)])
def test_the_budget_is_an_equal_share_of_at_most_two(cpus: float, training: int,
                                                     budget: int) -> None:
    assert thread_budget(cpus, training) == budget


@pytest.mark.usefixtures("restore_torch_threads")
def test_an_automatic_count_follows_the_update_and_the_budget() -> None:
    import torch

    from service.learner import native

    if not native.same_bits_on_any_count():
        pytest.skip("no native update with the same bits on any thread count here")
    auto = AutoThreads(None, budget=2)
    assert (auto.threads, auto.fit("pending")) == (1, False)  # before the first update
    assert auto.fit("native") and torch.get_num_threads() == auto.threads == 2
    auto.set_budget(1)  # a second run started
    assert auto.fit("native") and torch.get_num_threads() == auto.threads == 1
    auto.set_budget(2)
    assert not auto.fit("python") and auto.threads == 1


@pytest.mark.usefixtures("restore_torch_threads")
def test_a_fixed_count_does_not_move() -> None:
    import torch

    torch.set_num_threads(1)
    fixed = AutoThreads(3, budget=2)
    assert not fixed.fit("native") and fixed.threads == 3 and torch.get_num_threads() == 1


@pytest.mark.parametrize(("value", "parsed"), [
    ("auto", None), ("AUTO", None), ("", None), ("2", 2)])
def test_the_daemon_setting_reads_auto_and_numbers(monkeypatch: pytest.MonkeyPatch,
                                                   value: str, parsed: int | None) -> None:
    from service.settings import Settings

    monkeypatch.setenv("SIMGUARD_TORCH_THREADS", value)
    assert Settings().torch_threads == parsed
    assert Settings().fixed_torch_threads == (parsed or 1)


def test_a_bad_daemon_thread_count_names_the_setting(monkeypatch: pytest.MonkeyPatch) -> None:
    from pydantic import ValidationError

    from service.settings import Settings

    monkeypatch.setenv("SIMGUARD_TORCH_THREADS", "0")
    with pytest.raises(ValidationError, match="torch_threads"):
        Settings()
