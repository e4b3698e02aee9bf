"""`simguard serve` (the daemon and its REST API under uvicorn) and `simguard openapi` (write
the app's schema as YAML). `add_commands(subparsers)` registers both; also runnable as
`python -m service.serve_cli serve|openapi ...`."""

from __future__ import annotations

import argparse
import logging
import signal
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

FLAGS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("--host", {}), ("--port", {"type": int}), ("--data-dir", {}),
    ("--max-concurrent-runs", {"type": int}), ("--memory-budget-bytes", {"type": int}),
    ("--default-run-env", {"help": "env of the run created in an empty data dir ('': none)"}),
    ("--default-run-frames", {"type": int}),
    ("--insecure", {"action": "store_true", "help": "listen beyond loopback without a token"}),
)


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
    import uvicorn

    from service.api.app import create_app
    from service.exposure import check_exposure
    from service.settings import Settings

    given = {name[2:].replace("-", "_"): getattr(args, name[2:].replace("-", "_"))
             for name, _ in FLAGS}
    if args.no_default_run:
        given["default_run_env"] = ""
    settings = Settings(**{k: v for k, v in given.items() if v is not None})
    check_exposure(settings)  # beyond loopback: a token or --insecure, before anything else
    logging.basicConfig(level=settings.log_level.upper(),
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    host = f"[{settings.host}]" if ":" in settings.host else settings.host
    print(f"simguard: dashboard at http://{host}:{settings.port}/  "
          f"(API http://{host}:{settings.port}/api/v1, data in {settings.data_dir})",
          flush=True)
    config = uvicorn.Config(create_app(settings), host=settings.host, port=settings.port,
                            log_level=settings.log_level, access_log=False,
                            timeout_graceful_shutdown=int(settings.stop_timeout_s))
    # uvicorn handles SIGTERM (the app's shutdown checkpoints and stops the runs), then raises
    # it again under the handler found at start: make that a clean exit, status 0.
    signal.signal(signal.SIGTERM, _exit_cleanly)
    uvicorn.Server(config).run()
    return 0


def _exit_cleanly(signum: int, frame: object) -> None:
    raise SystemExit(0)


def add_commands(subparsers: Any) -> None:
    p = subparsers.add_parser("serve", help="run the training daemon and its REST API")
    for name, kw in FLAGS:
        p.add_argument(name, default=None, **kw)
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
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
