"""The detector process of deferred detection (`python -m service.detection.child FD`).

FD is one end of a socket pair to the run (service/detection/process.py). The first message is
(the run's config as JSON, whether actions are discrete); then batches `(epoch, records)`,
the records packed as arrays (service/detection/records.py), until None. Each batch is
answered with `("checked", (epoch, last frame, [LateFinding, ...]))`; a failure with
`("error", message)` before exiting.
"""

from __future__ import annotations

import sys
from multiprocessing.connection import Connection

from service.config import RunConfig
from service.detection import records
from service.detection.process import DetectorFailed, LateFinding
from service.envs import make_env


def serve(conn: Connection) -> None:
    config_json, discrete = conn.recv()
    config = RunConfig.model_validate_json(config_json)
    env, guard = make_env(config.model_copy(update={"detection": "inline"}))
    try:
        if guard is None:
            raise DetectorFailed(f"deferred detection for {config.env_id}: the run has no guard")
        checker = guard.checker()
        conn.send(("ready", None))
        while (message := conn.recv()) is not None:
            epoch, packed = message
            batch = records.unpack(packed, discrete, "the run's hand-off")
            found = []
            for frame, record in batch:
                violations = checker.check(record)
                if violations:
                    found.append(LateFinding(epoch, frame, tuple(violations)))
            conn.send(("checked", (epoch, batch[-1][0] if batch else None, found)))
    except EOFError:  # the run went away: nothing is left to check for
        pass
    except Exception as exc:  # the run fails with this message
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
        raise
    finally:
        env.close()


def main() -> None:
    conn = Connection(int(sys.argv[1]))
    try:
        serve(conn)
    finally:
        conn.close()


if __name__ == "__main__":
    main()
