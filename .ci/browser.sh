#!/usr/bin/env bash
# The checks that need a browser and a live server (called by .ci/run): the dashboard in
# Debian's headless Chromium, then schemathesis against a live uvicorn on loopback with
# openapi.yaml: no server errors, every response conforms to the schema.
set -euo pipefail
cd "$(dirname "$0")/.."
export DEBIAN_FRONTEND=noninteractive

if ! command -v chromium >/dev/null 2>&1; then
    apt-get update
    apt-get install -y --no-install-recommends chromium chromium-driver
fi
# Only the Python packages: the browser is Debian's, `playwright install` is never run.
python -m pip install --quiet playwright schemathesis

# tests/e2e/test_dashboard.py leaves its screenshot at artifacts/dashboard.png (kept by CI)
python -m pytest -q -m slow tests/e2e

PORT="${SIMGUARD_CI_PORT:-8818}"
DATA="$(mktemp -d)"
TOKEN="ci-$(python -c 'import secrets; print(secrets.token_hex(8))')"
# Auth on for reads too, so the schema's security is exercised; runs are capped and train one
# at a time, as schemathesis creates many.
SIMGUARD_API_TOKEN="$TOKEN" SIMGUARD_AUTH_READS=true SIMGUARD_MAX_RUNS=20 \
SIMGUARD_MAX_CONCURRENT_RUNS=1 SIMGUARD_DEFAULT_RUN_ENV="" \
    python -m service.serve_cli serve --host 127.0.0.1 --port "$PORT" --data-dir "$DATA" \
    > "$DATA/server.log" 2>&1 &
SERVER=$!
cleanup() {
    kill -TERM "$SERVER" 2>/dev/null || true
    wait "$SERVER" || true
    rm -rf "$DATA"
}
trap cleanup EXIT

python - "$PORT" <<'PY'
import sys, time, urllib.request
url = f"http://127.0.0.1:{sys.argv[1]}/readyz"
for _ in range(120):
    try:
        urllib.request.urlopen(url, timeout=2)
        sys.exit(0)
    except OSError:
        time.sleep(0.5)
sys.exit("the daemon did not become ready")
PY

# positive_data_acceptance is left out: a schema-valid env_id such as "0" is still no
# gymnasium env, and the API answers 422 naming it, as it must.
# run from the temporary directory: schemathesis keeps a cache in its working directory
ROOT="$PWD"
(cd "$DATA" && schemathesis run "$ROOT/openapi.yaml" --url "http://127.0.0.1:$PORT" \
    --header "Authorization: Bearer $TOKEN" \
    --checks all --exclude-checks positive_data_acceptance \
    --max-examples "${SIMGUARD_CI_EXAMPLES:-40}" --workers 1 --generation-deterministic)
if grep -E "Traceback|ERROR" "$DATA/server.log"; then
    echo "server logged errors during schemathesis" >&2
    exit 1
fi
