#!/usr/bin/env bash
# Create .venv and install simguard into it; do nothing when it is already done. After a
# complete install .venv/.setup-stamp holds a hash of pyproject.toml and of this script: while
# it matches, no pip runs at all (delete the stamp to force a reinstall). torch comes first and
# pinned: the CPU build of 2.13.0 is on local disk, while a bare `torch` would pull a multi-GB
# CUDA build.
set -euo pipefail
cd "$(dirname "$0")/.."
say() { echo "setup: $*" >&2; }

stamp=.venv/.setup-stamp
want=$(python3 -c 'import hashlib, sys
h = hashlib.sha256()
for name in sys.argv[1:]:
    with open(name, "rb") as f:
        h.update(f.read())
print(h.hexdigest())' pyproject.toml scripts/setup.sh)
if [ -x .venv/bin/python ] && [ -x .venv/bin/simguard ] && [ -f "$stamp" ] \
    && [ "$(cat "$stamp")" = "$want" ]; then
  say ".venv is up to date (pyproject.toml and scripts/setup.sh unchanged): nothing to install"
  exit 0
fi

start=$SECONDS
if [ ! -x .venv/bin/python ]; then
  say "creating .venv (python3 -m venv)"
  python3 -m venv .venv
fi
rm -f "$stamp"  # an install cut short must not leave a stamp that matches
. .venv/bin/activate
say "[1/3] upgrading pip"
pip install -q --upgrade pip
say "[2/3] installing torch==2.13.0 (the CPU build, from local disk; the longest step)"
pip install -q torch==2.13.0
say "[3/3] installing simguard and its dev tools (pip install -e '.[dev]')"
pip install -q -e '.[dev]'
echo "$want" > "$stamp"
say "done in $((SECONDS - start)) s; the next run skips pip while pyproject.toml is unchanged"
