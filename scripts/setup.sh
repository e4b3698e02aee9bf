#!/usr/bin/env bash
# Create .venv and install simguard into it. torch comes first and pinned: the CPU build of
# 2.13.0 is on local disk, while a bare `torch` would pull a multi-GB CUDA build.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
. .venv/bin/activate
pip install -q --upgrade pip
pip install -q torch==2.13.0
pip install -q -e '.[dev]'
