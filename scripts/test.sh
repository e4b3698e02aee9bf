#!/usr/bin/env bash
# The README's test command: set up a virtual environment and run the fast test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m venv .venv
. .venv/bin/activate
pip install -q --upgrade pip
pip install -q torch==2.13.0
pip install -q -e '.[dev]'
ruff check .
pytest -q "$@"
