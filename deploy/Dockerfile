# One image for the Ray head, the Ray workers and the coordinator of an aiea-service cluster
# (KubeRay, `ray up`, or `docker run` alone). Its default command is the coordinator.
# Build from the repository root (.dockerignore there keeps tests, archives and venvs out):
#   docker build -f deploy/Dockerfile -t aiea-service:ray2.60.1-py3.11 .
# Ray and Python versions here must equal pyproject.toml's (tests/workers/test_deploy.py checks).
ARG PYTHON_VERSION=3.11
FROM python:${PYTHON_VERSION}-slim

ARG RAY_VERSION=2.60.1
ENV PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    RAY_USAGE_STATS_ENABLED=0 \
    AIEA_TAICHI_CACHE=/opt/aiea/taichi-cache

# wget: KubeRay's readiness/liveness probes; procps: `ray stop` and debugging; tini: a proper PID 1.
RUN apt-get update \
 && apt-get install -y --no-install-recommends wget procps tini \
 && rm -rf /var/lib/apt/lists/*

# The CPU build of torch first (a bare `torch` spec would pull a multi-GB CUDA build).
RUN pip install torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu

WORKDIR /opt/aiea/src
COPY . .
RUN pip install "ray[default]==${RAY_VERSION}" . \
 && python -c "import ray, aiea_service, workers; assert ray.__version__ == '${RAY_VERSION}', ray.__version__"

# Compile the simulator's Taichi kernels (both layouts) into the image's offline cache for one
# Taichi thread, as every PPO worker and simulator actor runs (Taichi's cache key includes the
# thread count), so they start warm instead of paying the JIT (docs/throughput.md, "Kernel cache").
RUN python -m aiea_service.sim.warmup --threads 1

# Non-root, as KubeRay's samples run Ray; the archive volume is mounted at /data (deploy/README.md).
RUN useradd --create-home --uid 1000 ray \
 && mkdir -p /data \
 && chown -R ray:ray /data /opt/aiea/taichi-cache
USER ray
WORKDIR /home/ray
ENTRYPOINT ["/usr/bin/tini", "--"]
# Default: the coordinator, listening on all interfaces of the container on port 8000, archive
# on the /data volume. Without RAY_ADDRESS it starts a private Ray inside the container (one
# machine); with RAY_ADDRESS=host:6379 it joins that cluster. The token comes from
# AIEA_API_TOKEN (else one is generated and printed). KubeRay and `ray up` give the Ray
# containers their own commands, so this default matters only to the coordinator.
#   docker run -p 8000:8000 -e AIEA_API_TOKEN -v /data:/data aiea-service:ray2.60.1-py3.11
EXPOSE 8000
CMD ["aiea", "serve", "--host", "0.0.0.0", "--port", "8000", "--archive", "/data/aiea-runs"]
# Docker's health check: the coordinator's /api/health on the default port (open GET, loopback
# Host). Kubernetes ignores it (the manifests have their own probes); `ray up` turns it off on
# workers, which run no coordinator.
HEALTHCHECK --interval=30s --timeout=5s --start-period=120s --retries=3 \
    CMD wget -q -O /dev/null http://127.0.0.1:8000/api/health || exit 1
