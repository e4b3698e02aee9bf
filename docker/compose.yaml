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
      # SIMGUARD_API_TOKEN: "change-me"   # mutations then need Authorization: Bearer
      # SIMGUARD_DEFAULT_RUN_ENV: ""       # no demonstration run
    # runs checkpoint on SIGTERM; give them time before the engine kills the container
    stop_grace_period: 60s
    restart: unless-stopped

volumes:
  simguard-data:
