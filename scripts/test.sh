#!/usr/bin/env bash
# The README's test command: set up .venv, lint, run the fast test suite (slow tests: -m slow).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
. .venv/bin/activate
ruff check .
pytest -q "$@"
