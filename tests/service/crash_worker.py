"""Child process for the SIGKILL tests: trains (and sometimes restores) until it is killed.

argv: data_dir run_id|new seed [learner [database]]. Prints the run id once the run is open,
then works forever. `learner`: dqn (default, CartPole) or sac (SAC with prioritized replay on
Pendulum-v1); `database`: a postgresql:// URL (the cluster store) or "" (the embedded store,
the default).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import torch
from service_support import small_config

from service import Run
from service.storage.location import StoreLocation

LEARNERS = {"dqn": {}, "sac": {"env_id": "Pendulum-v1", "algo": "sac", "prioritized": True}}


def main() -> None:
    data_dir, run_id, seed = sys.argv[1], sys.argv[2], int(sys.argv[3])
    learner = LEARNERS[sys.argv[4] if len(sys.argv) > 4 else "dqn"]
    where = StoreLocation(Path(data_dir), (sys.argv[5] if len(sys.argv) > 5 else "") or None)
    torch.set_num_threads(1)
    if run_id == "new":
        run = Run.create(small_config(replay_capacity=300, block_size=50, **learner), where)
    else:
        run = Run.open(where, run_id)
    print(run.id, flush=True)
    rng = np.random.default_rng(seed)
    while True:
        run.step(int(rng.integers(10, 200)))
        if rng.random() < 0.3:
            target = int(rng.integers(run.oldest_restorable_frame(), run.frame + 1))
            run.restore(target, mode=str(rng.choice(["exact", "paper"])))


if __name__ == "__main__":
    main()
