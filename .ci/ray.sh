#!/usr/bin/env bash
# A throwaway Ray cluster on loopback for the executor suite: a head and one more node, one CPU
# each. They take 127.0.0.2 and 127.0.0.3 (loopback too): Ray turns 127.0.0.1 into the
# machine's outward address, and these tests talk over loopback only.
#   bash .ci/ray.sh start DIR   # installs ray into the active Python if missing, starts the two
#                               # nodes with DIR as Ray's temp dir, prints the head's address
#   bash .ci/ray.sh stop DIR    # stops every Ray process of this machine (DIR stays)
# Ray's token authentication stays on: the token is DIR/token, and clients need
# RAY_AUTH_TOKEN_PATH=DIR/token (the caller exports it).
set -euo pipefail
cmd=${1:?usage: ray.sh start|stop DIR}
dir=${2:?usage: ray.sh start|stop DIR}
head_ip=${SIMGUARD_RAY_HEAD_IP:-127.0.0.2}
node_ip=${SIMGUARD_RAY_NODE_IP:-127.0.0.3}
export RAY_AUTH_TOKEN_PATH="$dir/token"

free_port() {
    python3 -c 'import socket, sys; s=socket.socket(); s.bind((sys.argv[1], 0)); print(s.getsockname()[1])' "$1"
}

case "$cmd" in
start)
    if ! python -c 'import ray' 2>/dev/null; then
        echo "ray.sh: installing ray (the cluster extra's executor)" >&2
        python -m pip install -q "ray>=2.40" >&2
    fi
    mkdir -p "$dir"
    python3 -c 'import secrets; print(secrets.token_hex(32))' >"$dir/token"
    chmod 600 "$dir/token"
    port=$(free_port "$head_ip")
    ray start --head --node-ip-address "$head_ip" --port "$port" --num-cpus 1 \
        --include-dashboard false --disable-usage-stats --temp-dir "$dir/ray" \
        >"$dir/head.log" 2>&1 \
        || { cat "$dir/head.log" >&2; exit 1; }
    ray start --address "$head_ip:$port" --node-ip-address "$node_ip" --num-cpus 1 \
        --disable-usage-stats >"$dir/node.log" 2>&1 \
        || { cat "$dir/node.log" >&2; ray stop --force >&2; exit 1; }
    echo "$head_ip:$port"
    ;;
stop)
    ray stop >"$dir/stop.log" 2>&1 || ray stop --force >>"$dir/stop.log" 2>&1 || true
    tail -n 1 "$dir/stop.log" >&2
    ;;
*)
    echo "usage: ray.sh start|stop DIR" >&2
    exit 2
    ;;
esac
