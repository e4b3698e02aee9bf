#!/usr/bin/env bash
# A throwaway PostgreSQL cluster on loopback for the tests of the cluster store.
#   bash .ci/postgres.sh start DIR   # installs PostgreSQL (Debian) if missing, starts a cluster
#                                    # in DIR, prints its URL (postgresql://...) on stdout
#   bash .ci/postgres.sh stop DIR    # stops it (DIR stays; remove it yourself)
# initdb refuses to run as root: as root the cluster belongs to the `postgres` user (created
# when missing), otherwise to the caller.
set -euo pipefail
cmd=${1:?usage: postgres.sh start|stop DIR}
dir=${2:?usage: postgres.sh start|stop DIR}

bindir() {
    if command -v initdb >/dev/null && command -v pg_ctl >/dev/null; then
        dirname "$(readlink -f "$(command -v initdb)")"
        return
    fi
    ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -n 1
}

as_owner() {
    if [ "$(id -u)" = 0 ]; then
        runuser -u postgres -- "$@"
    else
        "$@"
    fi
}

case "$cmd" in
start)
    bin=$(bindir)
    if [ -z "$bin" ] || [ ! -x "$bin/initdb" ]; then
        echo "postgres.sh: installing PostgreSQL from Debian" >&2
        apt-get update -qq >&2
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq postgresql >&2
        bin=$(bindir)
    fi
    if [ "$(id -u)" = 0 ] && ! id postgres >/dev/null 2>&1; then
        useradd --system --home-dir /nonexistent --shell /usr/sbin/nologin postgres
    fi
    mkdir -p "$dir"
    [ "$(id -u)" = 0 ] && chown postgres "$dir"
    port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
    as_owner "$bin/initdb" -D "$dir/data" -U simguard -A trust -E UTF8 >"$dir/initdb.log" 2>&1 \
        || { cat "$dir/initdb.log" >&2; exit 1; }
    # fsync stays on: the crash tests rely on committed transactions surviving a kill.
    # wal_init_zero/wal_recycle off: on copy-on-write virtual disks (this CI's) an fdatasync
    # after overwriting preallocated WAL takes ~4 ms against ~0.3 ms after appending to fresh
    # blocks; PostgreSQL documents both settings for such storage.
    as_owner "$bin/pg_ctl" -D "$dir/data" -l "$dir/data/server.log" -w -t 60 \
        -o "-c listen_addresses=127.0.0.1 -p $port -k $dir/data -c max_connections=200 \
            -c wal_init_zero=off -c wal_recycle=off" \
        start >&2 || { cat "$dir/data/server.log" >&2; exit 1; }
    as_owner "$bin/createdb" -h 127.0.0.1 -p "$port" -U simguard simguard_test >&2
    echo "postgresql://simguard@127.0.0.1:$port/simguard_test"
    ;;
stop)
    bin=$(bindir)
    as_owner "$bin/pg_ctl" -D "$dir/data" -m fast -w stop >&2 || true
    ;;
*)
    echo "usage: postgres.sh start|stop DIR" >&2
    exit 2
    ;;
esac
