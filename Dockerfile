# One image for every soccer-host service (and the Zenoh router); docker-compose.yml picks
# the service by command.
#   docker build --network host -t soccer-host .
#   docker run --rm soccer-host --help
#
# Base: Debian 12 "bookworm" with Python 3.11, pinned by tag (the bare `python:3.11-slim`
# moves to each new Debian release). Builds are reproducible: every dependency is installed
# at the exact version of constraints.txt (`make constraints` writes it from the venv).
# Layers, so that a code change rebuilds only the last two small ones:
#   deps  - apt packages + every dependency (from pyproject.toml, pinned by constraints.txt)
#   build - the project installed by pip into a staging root (a throw-away stage)
#   final - deps + the staged install: one copy of the code, in site-packages
# Works with the classic builder (Debian's docker-compose 1.29) and with BuildKit.
ARG BASE=python:3.11-slim-bookworm

FROM ${BASE} AS deps
# on every stage (they inherit it): .ci/compose-e2e.sh removes the untagged images a rebuild
# leaves behind by this label, and nothing else
LABEL org.opencontainers.image.title="soccer-host"
ENV PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1
# libglib: OpenCV's video capture; the rest of the wheels are self-contained
RUN apt-get update \
 && apt-get install -y --no-install-recommends libglib2.0-0 \
 && rm -rf /var/lib/apt/lists/*
COPY constraints.txt pyproject.toml /tmp/deps/
# only the dependency list of pyproject.toml, so this layer is cached until it or the
# constraints change; setuptools is the build backend of the next stage
RUN cd /tmp/deps \
 && python -c "import tomllib; print('\n'.join(tomllib.load(open('pyproject.toml', 'rb'))['project']['dependencies']))" > requirements.txt \
 && pip install -c constraints.txt setuptools -r requirements.txt \
 && rm -rf /tmp/deps

FROM deps AS build
WORKDIR /build
COPY pyproject.toml README.md ./
COPY soccer ./soccer
RUN pip install --no-deps --no-build-isolation --root /staging .

FROM deps
# an unprivileged user that may open serial radios and cameras; /data is where compose
# mounts the named volume (it takes this directory's owner); no VOLUME here, so no
# anonymous volumes are left behind
RUN useradd --create-home --groups dialout,video soccer \
 && mkdir -p /data && chown soccer /data
USER soccer
WORKDIR /home/soccer
# the heartbeat file of soccer/fabric/health.py; /dev/shm is fresh on every container start.
# NUMBA_CACHE_DIR: the loop step's compiled kernels (soccer/control/kernels.py), filled at
# build time below and writable by the service user (a CPU unlike the build machine's
# compiles again at start, into the container's layer)
ENV SOCCER_HEALTH_FILE=/dev/shm/soccer-health \
    NUMBA_CACHE_DIR=/home/soccer/.cache/numba
ENTRYPOINT ["soccer-host"]
CMD ["--help"]
# last, so that a code change rebuilds nothing after it (each step is a full copy of the
# image on the vfs storage driver)
COPY --from=build /staging/ /
# compile the kernels once, here, so a control container is ready in seconds (small layer)
RUN python -m soccer.control.warm
