"""Child process for the mid-commit SIGKILL test: trains a run to frame 250 (checkpoints at 100
and 200 committed), then stops inside the transaction of the checkpoint at 300, after every
row of it was written and before COMMIT, prints `in-commit`, and waits to be killed.

argv: data_dir database|"" (the embedded store)."""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

import torch
from service_support import small_config

from service import Run
from service.storage.location import StoreLocation


def main() -> None:
    torch.set_num_threads(1)
    where = StoreLocation(Path(sys.argv[1]), sys.argv[2] or None)
    run = Run.create(small_config(replay_capacity=300, block_size=100), where)
    run.step(250)
    print(run.id, run.digest(), flush=True)
    blobs = run.storage.blobs
    staged = blobs.commit_staged

    def stall(db: Any, skip: set[str]) -> None:
        staged(db, skip)  # the blobs too, in PostgreSQL: all of it inside the transaction
        print("in-commit", flush=True)
        time.sleep(600)

    blobs.commit_staged = stall  # type: ignore[method-assign]
    run.step(50)


if __name__ == "__main__":
    main()
