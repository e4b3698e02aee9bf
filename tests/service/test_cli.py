from __future__ import annotations

from pathlib import Path

import pytest

from service.cli import main

SMALL = ["--replay-capacity", "400", "--block-size", "100", "--hidden-sizes", "16",
         "--learning-starts", "50", "--batch-size", "16"]


def run_id_of(out: str) -> str:
    return out.split()[1]


# `train` sets this process's torch threads, which are process-wide
pytestmark = pytest.mark.usefixtures("restore_torch_threads")


def test_train_runs_restore_on_one_data_dir(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    data = str(tmp_path / "data")
    assert main(["train", "CartPole-v1", "--frames", "450", "--data-dir", data, *SMALL]) == 0
    out, err = capsys.readouterr()
    run = run_id_of(out)
    assert "frame 450" in out and "fps" in err and "violations 0" in err
    assert main(["runs", "--data-dir", data]) == 0
    table = capsys.readouterr().out
    assert run in table and "CartPole-v1" in table and "450" in table
    assert main(["restore", run, "--frame", "250", "--data-dir", data]) == 0
    assert "to frame 200 (exact, checkpoint 200)" in capsys.readouterr().out
    assert main(["restore", run, "--frame", "150", "--mode", "paper", "--data-dir", data]) == 0
    assert "case" in capsys.readouterr().out
    assert main(["train", "CartPole-v1", "--frames", "100", "--resume", run,
                 "--data-dir", data]) == 0
    assert "frame 250" in capsys.readouterr().out


def test_bad_input_is_a_clear_error(tmp_path: Path,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    data = str(tmp_path / "data")
    assert main(["train", "CartPole-v1", "--frames", "10", "--data-dir", data,
                 "--gamma", "2"]) == 2
    assert "gamma" in capsys.readouterr().err
    assert main(["train", "NoSuchEnv-v0", "--frames", "10", "--data-dir", data]) == 2
    assert "env_id='NoSuchEnv-v0'" in capsys.readouterr().err
    assert main(["runs", "--data-dir", data]) == 0
    assert "NoSuchEnv" not in capsys.readouterr().out  # a failed create leaves nothing
    assert main(["restore", "nope", "--frame", "1", "--data-dir", data]) == 2
    assert "run 'nope' not found" in capsys.readouterr().err


def test_train_a_box_env_with_sac_and_per_then_resume(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    data = str(tmp_path / "data")
    assert main(["train", "Pendulum-v1", "--algo", "sac", "--prioritized", "on",
                 "--frames", "250", "--data-dir", data, *SMALL]) == 0
    out, err = capsys.readouterr()
    run = run_id_of(out)
    # the automatic thread count: SAC's native update takes two of two or more cores
    from service.learner import native
    from service.torch_threads import thread_budget, usable_cpus

    threads = thread_budget(usable_cpus(), 1) if native.same_bits_on_any_count() else 1
    assert err.splitlines()[-1].endswith(f"threads {threads}")
    assert main(["train", "Pendulum-v1", "--frames", "100", "--resume", run,
                 "--data-dir", data]) == 0
    assert "frame 350" in capsys.readouterr().out
    assert main(["train", "CartPole-v1", "--algo", "td3", "--frames", "10",
                 "--data-dir", data]) != 0
    assert "algo='td3': needs a Box action space" in capsys.readouterr().err
