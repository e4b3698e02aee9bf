"""`simguard serve` (the daemon and its REST API under uvicorn) and `simguard openapi` (write
the app's schema as YAML). `add_commands(subparsers)` registers both; also runnable as
`python -m service.serve_cli serve|openapi ...`."""

from __future__ import annotations

import argparse
import logging
import os
import signal
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from service.errors import SimguardError

FLAGS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("--host", {}), ("--port", {"type": int}), ("--data-dir", {}),
    ("--database", {"help": "postgresql://... : runs' rows and blobs in PostgreSQL (the "
                            "cluster store; default: SQLite and files in --data-dir)"}),
    ("--executor", {"choices": ["local", "ray"],
                    "help": "where runs train: local processes (default) or a Ray cluster"}),
    ("--ray-address", {"help": "HOST:PORT of the Ray cluster's head (--executor ray)"}),
    ("--ray-num-cpus", {"type": float, "help": "CPUs each run's Ray actor reserves (1)"}),
    ("--max-concurrent-runs", {"type": int}), ("--memory-budget-bytes", {"type": int}),
    ("--default-run-env", {"help": "env of the run created in an empty data dir ('': none)"}),
    ("--default-run-frames", {"type": int}),
    ("--log-level", {"choices": ["critical", "error", "warning", "info", "debug"]}),
    ("--log-format", {"choices": ["text", "json"], "help": "text (default) or json lines"}),
    ("--insecure", {"action": "store_true", "help": "listen beyond loopback without a token"}),
)
log = logging.getLogger("simguard.serve")


def openapi_yaml() -> str:
    from service.api.app import create_app
    from service.settings import Settings

    # a fixed data dir: the schema must not depend on where it was generated
    app = create_app(Settings(data_dir=Path("simguard-data")), start_daemon=False)
    return yaml.safe_dump(app.openapi(), sort_keys=False, allow_unicode=True, width=100)


def cmd_openapi(args: argparse.Namespace) -> int:
    text = openapi_yaml()
    if args.output == "-":
        sys.stdout.write(text)
    else:
        Path(args.output).write_text(text)
        print(f"wrote {args.output}", file=sys.stderr)
    return 0


def cmd_serve(args: argparse.Namespace) -> int:
    # SIGINT and SIGTERM take one path: uvicorn's handler runs the app's shutdown (every run
    # checkpoints), then raises the signal again under the handler found at start; this one
    # makes that (or a signal before uvicorn started) a clean exit with status 0.
    signal.signal(signal.SIGINT, _exit_cleanly)
    signal.signal(signal.SIGTERM, _exit_cleanly)
    from service.data_lock import DataLock
    from service.exposure import check_exposure
    from service.listener import bind_listener, bound_port
    from service.logs import configure_logging
    from service.settings import Settings

    given = {name[2:].replace("-", "_"): getattr(args, name[2:].replace("-", "_"))
             for name, _ in FLAGS}
    if args.no_default_run:
        given["default_run_env"] = ""
    settings = Settings.build(given, args.config)
    check_exposure(settings)  # beyond loopback: a token or --insecure, before anything else
    configure_logging(settings.log_level, settings.log_format)
    if settings.database is not None:
        # unreachable, not migratable, or owned by another daemon: told before binding (the
        # daemon's own Registry then takes the database's lock for good)
        from service.daemon.registry import Registry

        Registry(settings.store).close()
    executor = None
    if settings.executor != "local":  # a cluster it cannot reach: told before binding too
        from service.executor.factory import open_executor

        executor = open_executor(settings)
    data_dir = Path(settings.data_dir)
    # the port first, then the data directory's lock, then anything in it: a start that
    # fails leaves the directory as it found it
    try:
        sock = bind_listener(settings.host, settings.port, data_dir)
        try:
            lock = DataLock.acquire(data_dir, "simguard serve", port=bound_port(sock))
        except BaseException:
            sock.close()
            raise
    except BaseException:
        if executor is not None:
            executor.close()
        raise
    try:
        import uvicorn  # the heavy imports wait until this daemon knows it may start

        from service.api.app import create_app

        port = bound_port(sock)
        host = f"[{settings.host}]" if ":" in settings.host else settings.host
        print(f"simguard: dashboard at http://{host}:{port}/  "
              f"(API http://{host}:{port}/api/v1, data in {settings.store.describe()})",
              flush=True)
        log.info("serving on %s:%d, data in %s (pid %d)", host, port, data_dir, os.getpid(),
                 extra={"event": "serve", "port": port, "data_dir": str(data_dir)})
        app = create_app(settings, data_lock=lock, executor=executor)
        config = uvicorn.Config(app, host=settings.host,
                                port=port, log_level=settings.log_level, log_config=None,
                                access_log=False,
                                timeout_graceful_shutdown=int(settings.stop_timeout_s))
        server = uvicorn.Server(config)
        server.run(sockets=[sock])
        if not server.started:  # the app's start-up failed (uvicorn logged why)
            return 1
    finally:
        sock.close()
        lock.release()
        log.info("stopped; data directory released", extra={"event": "stopped"})
    return 0


def _exit_cleanly(signum: int, frame: object) -> None:
    raise SystemExit(0)


def add_commands(subparsers: Any) -> None:
    p = subparsers.add_parser("serve", help="run the training daemon and its REST API")
    for name, kw in FLAGS:
        p.add_argument(name, default=None, **kw)
    p.add_argument("--config", type=Path, metavar="FILE",
                   help="daemon settings as YAML or JSON (flags and SIMGUARD_* win over it)")
    p.add_argument("--no-default-run", action="store_true",
                   help="do not create the default run in an empty data directory")
    p.set_defaults(func=cmd_serve)
    p = subparsers.add_parser("openapi", help="write the REST API's OpenAPI schema (YAML)")
    p.add_argument("-o", "--output", default="-", help="file to write (default: stdout)")
    p.set_defaults(func=cmd_openapi)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="simguard")
    add_commands(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except (SimguardError, ValidationError) as exc:  # as `simguard` reports it
        from service.cli import error_lines

        for line in error_lines(exc):
            print(f"simguard {args.command}: error: {line}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
