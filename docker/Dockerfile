# Image for running climb-rl on a Ray cluster (KubeRay, docker/compose.yaml, or plain `docker run`).
#
#   docker build -f docker/Dockerfile -t climb-rl:0.2.0 .                          # CPU (head and workers)
#   docker build -f docker/Dockerfile --build-arg TORCH_INDEX=https://download.pytorch.org/whl/cu128 \
#       -t climb-rl:0.2.0-cuda .                                                   # CUDA learner
#   mkdir -p runs && docker run --rm -v "$PWD/runs:/runs" climb-rl:0.2.0 climb train default
#
# Build arguments:
#   BASE_IMAGE        any Debian-based image with python3 (>= 3.11) and its venv module
#                     (default python:3.11-slim-bookworm; docker/make-base.sh makes one with debootstrap)
#   TORCH_INDEX       package index that serves torch (default: PyTorch's CPU wheels)
#   TORCH_FIND_LINKS  a folder of wheels visible to the build that holds the torch wheel; when set it is
#                     used instead of TORCH_INDEX, e.g. `buildah bud -v /opt/wheels:/wheels:ro
#                     --build-arg TORCH_FIND_LINKS=/wheels ...` (docker/smoke.sh does this)
#
# Versions: every package is installed with `-c constraints.txt`, the file `make install` uses, so the
# image runs the versions of the tests (Ray included: every node and the submitting client must run the
# same Ray). The package is installed once, as a wheel into /opt/climb (a venv); no copy of the sources
# stays in the image. Every Ray node (head and workers) runs this image; `climb submit` ships only the
# (small) working dir on top. Build context = repository root.
#
# Run folders: /runs (WORKDIR /work has `runs` -> /runs, so the default logging.logdir lands there). The
# image's user is uid/gid 1000; a bind-mounted host folder must be writable by it (the entrypoint says
# how when it is not). `ray start` under the entrypoint handles token authentication (Ray >= 2.52 turns
# it on by default): see docker/entrypoint.sh and docs/cluster.md.
ARG BASE_IMAGE=python:3.11-slim-bookworm

# ---- build: the package's wheel (this stage is thrown away) ---------------------------------------------
FROM ${BASE_IMAGE} AS build
WORKDIR /src
COPY constraints.txt pyproject.toml README.md LICENSE ./
COPY climb ./climb
COPY algos ./algos
COPY curricula ./curricula
COPY cluster ./cluster
RUN python3 -m venv /opt/build \
 && /opt/build/bin/pip install --no-cache-dir --disable-pip-version-check -q -c constraints.txt setuptools \
 && /opt/build/bin/pip wheel --no-cache-dir --disable-pip-version-check --no-build-isolation --no-deps \
        -w /dist .

# ---- the image -----------------------------------------------------------------------------------------
FROM ${BASE_IMAGE}
ARG TORCH_INDEX=https://download.pytorch.org/whl/cpu
ARG TORCH_FIND_LINKS=

# EGL + Mesa (llvmpipe): headless MuJoCo rendering for evaluation videos (MUJOCO_GL=egl); on a GPU node
# the NVIDIA container toolkit adds the driver's EGL (NVIDIA_DRIVER_CAPABILITIES below includes graphics).
# wget: KubeRay's liveness/readiness probes call it. tini: PID 1 that reaps and forwards signals.
# A numeric, non-root user (uid/gid 1000, KubeRay's convention) so that runAsNonRoot / restricted pod
# security can verify it. /runs and /home/ray/.ray (where Ray keeps the auth token) belong to it, so a
# named volume mounted there starts out writable.
RUN apt-get update \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
        libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0 wget tini \
 && rm -rf /var/lib/apt/lists/* \
 && groupadd --gid 1000 ray \
 && useradd --uid 1000 --gid 1000 --create-home --shell /bin/bash ray \
 && mkdir -p /runs /work /home/ray/.ray \
 && ln -s /runs /work/runs \
 && chown 1000:1000 /runs /work /home/ray/.ray \
 && chmod 700 /home/ray/.ray

ENV VIRTUAL_ENV=/opt/climb \
    PATH=/opt/climb/bin:$PATH \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    MUJOCO_GL=egl \
    PYOPENGL_PLATFORM=egl \
    OMP_NUM_THREADS=1 \
    PYTHONUNBUFFERED=1 \
    RAY_USAGE_STATS_ENABLED=0 \
    NVIDIA_DRIVER_CAPABILITIES=compute,utility,graphics

# torch first, on its own: the pinned CPU (or CUDA) build from the given wheel folder or index, never a
# guess from PyPI; its own dependencies then come from PyPI at the pinned versions.
RUN --mount=type=bind,source=constraints.txt,target=/tmp/constraints.txt \
    install -m 644 /tmp/constraints.txt /opt/climb-constraints.txt \
 && python3 -m venv /opt/climb \
 && if [ -n "$TORCH_FIND_LINKS" ]; then \
        pip install --no-cache-dir --no-deps --no-index --find-links "$TORCH_FIND_LINKS" \
            -c /opt/climb-constraints.txt torch \
     && pip install --no-cache-dir -c /opt/climb-constraints.txt torch; \
    else \
        pip install --no-cache-dir --index-url "$TORCH_INDEX" -c /opt/climb-constraints.txt torch; \
    fi

# The dependencies (from pyproject.toml, at the versions of constraints.txt) before the package itself:
# editing code does not invalidate this slow layer.
RUN --mount=type=bind,source=pyproject.toml,target=/tmp/pyproject.toml \
    python3 -c "import tomllib; deps = tomllib.load(open('/tmp/pyproject.toml', 'rb'))['project']['dependencies']; \
print('\n'.join(deps))" > /tmp/requirements.txt \
 && pip install --no-cache-dir -c /opt/climb-constraints.txt -r /tmp/requirements.txt \
 && rm /tmp/requirements.txt

# The package: its wheel from the build stage, mounted for this step only (nothing of it stays behind),
# then the build-time check, as the image's user from a folder without sources: the package imports
# from site-packages, its versions are those of constraints.txt, the shipped experiments resolve by
# name, and one EGL frame renders.
RUN --mount=type=bind,from=build,source=/dist,target=/tmp/dist \
    --mount=type=bind,source=docker,target=/tmp/docker \
    pip install --no-cache-dir --no-deps /tmp/dist/*.whl \
 && pip check \
 && install -m 755 /tmp/docker/entrypoint.sh /usr/local/bin/climb-entrypoint \
 && cd /tmp && setpriv --reuid=1000 --regid=1000 --clear-groups env HOME=/home/ray \
        python /tmp/docker/image_check.py /opt/climb-constraints.txt

USER 1000:1000
WORKDIR /work
ENTRYPOINT ["/usr/bin/tini", "--", "/usr/local/bin/climb-entrypoint"]
CMD ["climb", "--help"]
