# simguard daemon: `docker build -f docker/Dockerfile -t simguard .` from the repository root
# (.dockerignore keeps the context to what is copied below). It listens on 0.0.0.0, so it starts
# only with a token (`-e SIMGUARD_API_TOKEN=...`) or with SIMGUARD_INSECURE=1.
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 \
    SIMGUARD_HOST=0.0.0.0 SIMGUARD_PORT=8000 SIMGUARD_DATA_DIR=/data \
    SIMGUARD_NATIVE_DIR=/opt/simguard/native

RUN useradd --create-home --uid 10001 simguard \
    && mkdir -p /data && chown simguard:simguard /data

WORKDIR /app
# CPU-only torch first, from PyTorch's index: the default one would pull CUDA builds.
RUN pip install --index-url https://download.pytorch.org/whl/cpu "torch==2.13.0"
COPY pyproject.toml README.md ./
COPY detectors ./detectors
COPY scenes ./scenes
COPY service ./service
# EXTRAS=cluster (compose's cluster profile) adds the Ray executor and the PostgreSQL store
ARG EXTRAS=""
RUN pip install ".${EXTRAS:+[$EXTRAS]}"
# The guard's C hot path (detectors/native) and SAC's and TD3's native update
# (service/learner/native), built here against the installed MuJoCo and torch so that the
# daemon's non-root user never compiles; the compilers leave the image again.
RUN apt-get update \
    && apt-get install -y --no-install-recommends gcc g++ libc6-dev ninja-build \
    && python -m detectors.native && python -m service.learner.native \
    && apt-get purge -y gcc g++ libc6-dev ninja-build && apt-get autoremove -y \
    && rm -rf /var/lib/apt/lists/*

USER simguard
VOLUME ["/data"]
EXPOSE 8000
HEALTHCHECK --interval=30s --timeout=5s --start-period=60s --retries=3 \
    CMD ["python", "-c", "import os, urllib.request; urllib.request.urlopen('http://127.0.0.1:' + os.environ.get('SIMGUARD_PORT', '8000') + '/healthz', timeout=4)"]
# Exec form: simguard is PID 1 and gets SIGTERM itself; runs checkpoint before it exits.
STOPSIGNAL SIGTERM
CMD ["simguard", "serve"]
