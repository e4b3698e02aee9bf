#!/usr/bin/env bash
# The README's run command: set up .venv, then start the daemon with its default guarded run
# (ThinWall-v0) and the dashboard on http://127.0.0.1:8000/ (SIMGUARD_PORT to change).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
. .venv/bin/activate
exec simguard serve --host "${SIMGUARD_HOST:-127.0.0.1}" --port "${SIMGUARD_PORT:-8000}" \
    --data-dir "${SIMGUARD_DATA_DIR:-./simguard-data}"
