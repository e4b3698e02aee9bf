#!/usr/bin/env bash
# The README's run command: set up .venv, then run the main job.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
. .venv/bin/activate
exec simguard scan "${SIMGUARD_ENV:-Hopper-v5}" --steps "${SIMGUARD_STEPS:-5000}"
