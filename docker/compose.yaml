# docker compose -f docker/compose.yaml up --build ; dashboard on http://127.0.0.1:8000/
# The cluster profile (runs as Ray actors on Ray worker containers, state in PostgreSQL;
# dashboard on http://127.0.0.1:8001/):
#   export RAY_AUTH_TOKEN=$(python3 -c 'import secrets; print(secrets.token_hex(32))')
#   SIMGUARD_API_TOKEN=change-me docker compose -f docker/compose.yaml --profile cluster \
#       up --build --scale ray-worker=2 simguard-cluster
services:
  simguard:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: simguard:latest
    ports:
      - "127.0.0.1:8000:8000"
    volumes:
      - simguard-data:/data
    environment:
      SIMGUARD_MAX_CONCURRENT_RUNS: "2"
      # It listens on 0.0.0.0 inside the container: it refuses to start without a token
      # (`SIMGUARD_API_TOKEN=... docker compose ... up`; mutations then need
      # Authorization: Bearer) unless SIMGUARD_INSECURE=1 is set.
      SIMGUARD_API_TOKEN: "${SIMGUARD_API_TOKEN:-}"
      SIMGUARD_INSECURE: "${SIMGUARD_INSECURE:-false}"
      # SIMGUARD_DEFAULT_RUN_ENV: ""       # no demonstration run
    # runs checkpoint on SIGTERM; give them time before the engine kills the container
    stop_grace_period: 60s
    restart: unless-stopped

  # --- the cluster profile -----------------------------------------------------------------
  postgres:
    profiles: ["cluster"]
    image: postgres:16
    environment:
      POSTGRES_USER: simguard
      POSTGRES_PASSWORD: "${SIMGUARD_PG_PASSWORD:-simguard}"
      POSTGRES_DB: simguard
    volumes:
      - simguard-pg:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "simguard", "-d", "simguard"]
      interval: 5s
      timeout: 5s
      retries: 12
    restart: unless-stopped

  ray-head:
    profiles: ["cluster"]
    build:
      context: ..
      dockerfile: docker/Dockerfile
      args:
        EXTRAS: cluster
    image: simguard:cluster
    # no CPUs of its own: runs train on the workers
    command: ["ray", "start", "--head", "--port", "6379", "--num-cpus", "0",
              "--include-dashboard", "false", "--disable-usage-stats", "--block"]
    environment:
      # every node and the daemon share one token (Ray's token authentication)
      RAY_AUTH_TOKEN: "${RAY_AUTH_TOKEN:-}"
    shm_size: 1gb  # Ray's object store lives in /dev/shm
    healthcheck:
      test: ["CMD", "ray", "health-check", "--address", "ray-head:6379"]
      interval: 5s
      timeout: 10s
      retries: 12
    restart: unless-stopped

  ray-worker:
    profiles: ["cluster"]
    image: simguard:cluster
    # each run's actor reserves SIMGUARD_RAY_NUM_CPUS (1) of these
    command: ["ray", "start", "--address", "ray-head:6379", "--num-cpus",
              "${RAY_WORKER_CPUS:-2}", "--disable-usage-stats", "--block"]
    environment:
      RAY_AUTH_TOKEN: "${RAY_AUTH_TOKEN:-}"
    shm_size: 1gb
    depends_on:
      ray-head:
        condition: service_healthy
    restart: unless-stopped

  simguard-cluster:
    profiles: ["cluster"]
    image: simguard:cluster
    ports:
      - "127.0.0.1:8001:8000"
    volumes:
      - simguard-cluster-data:/data  # the lock file only: runs live in PostgreSQL
    environment:
      SIMGUARD_EXECUTOR: ray
      SIMGUARD_RAY_ADDRESS: "ray-head:6379"
      SIMGUARD_DATABASE: "postgresql://simguard:${SIMGUARD_PG_PASSWORD:-simguard}@postgres:5432/simguard"
      SIMGUARD_MAX_CONCURRENT_RUNS: "${SIMGUARD_MAX_CONCURRENT_RUNS:-4}"
      SIMGUARD_API_TOKEN: "${SIMGUARD_API_TOKEN:-}"
      SIMGUARD_INSECURE: "${SIMGUARD_INSECURE:-false}"
      RAY_AUTH_TOKEN: "${RAY_AUTH_TOKEN:-}"
    # a Ray driver runs on a node of its cluster: the daemon's container joins with no CPUs,
    # then simguard replaces the shell, so SIGTERM reaches it and the runs checkpoint
    command: ["sh", "-c", "ray start --address \"$$SIMGUARD_RAY_ADDRESS\" --num-cpus 0
              --disable-usage-stats && exec simguard serve"]
    shm_size: 1gb
    depends_on:
      postgres:
        condition: service_healthy
      ray-head:
        condition: service_healthy
    stop_grace_period: 60s
    restart: unless-stopped

volumes:
  simguard-data:
  simguard-pg:
  simguard-cluster-data:
