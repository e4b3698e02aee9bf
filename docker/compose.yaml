# docker compose -f docker/compose.yaml up --build ; dashboard on http://127.0.0.1:8000/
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

volumes:
  simguard-data:
