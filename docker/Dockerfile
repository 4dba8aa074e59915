# One image for the API and the workers. It is built by the README's own installer
# (scripts/install.sh): the same Debian packages (scripts/system-packages.txt) and the same
# pip install, so the image and a hand-made machine cannot drift apart. Needs BuildKit (the
# default builder of Docker 23 and later; DOCKER_BUILDKIT=1 on older engines).
#
#   docker compose -f docker/compose.yaml build        (context: the repository root)
#   docker run --rm paloc-gt:latest version --packages
#
# BASE: any Debian 12 image with python3.11 and its venv module; the public default for
# users, a locally made one (scripts/docker-local-images.sh) where no registry is reachable.
ARG BASE=python:3.11-slim-bookworm
FROM ${BASE}

# optional dependency groups: the service's (server) always, e.g. --build-arg
# PALOC_EXTRAS=server,test for the test tools too
ARG PALOC_EXTRAS="server"
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    MPLBACKEND=Agg

WORKDIR /app
# Two passes of the same installer: the first, with the package metadata only, installs every
# dependency (its layer is reused until pyproject.toml or the installer change); the second adds
# the sources, which then takes seconds. pip's downloads stay in a BuildKit cache, not in the
# image. An optional build secret `pip-cert` is a CA bundle for pip (a TLS-intercepting proxy).
COPY pyproject.toml ./
COPY scripts/install.sh scripts/system-packages.txt scripts/constraints.txt scripts/
# (README.md is the package's long description only: an empty one keeps README edits from
# rebuilding the dependency layer; the second pass installs with the real one)
RUN --mount=type=cache,target=/root/.cache/pip,sharing=locked \
    --mount=type=secret,id=pip-cert \
    if [ -s /run/secrets/pip-cert ]; then export PIP_CERT=/run/secrets/pip-cert; fi \
    && touch README.md \
    && PALOC_EXTRAS="${PALOC_EXTRAS}" PYTHON=python3.11 bash scripts/install.sh \
    && rm -rf /var/lib/apt/lists/*
COPY README.md ./
COPY worker/ worker/
COPY server/ server/
RUN --mount=type=cache,target=/root/.cache/pip,sharing=locked \
    --mount=type=secret,id=pip-cert \
    if [ -s /run/secrets/pip-cert ]; then export PIP_CERT=/run/secrets/pip-cert; fi \
    && PALOC_EXTRAS="${PALOC_EXTRAS}" PYTHON=python3.11 bash scripts/install.sh \
    && rm -rf /var/lib/apt/lists/*

RUN useradd --uid 10001 --user-group --create-home --shell /usr/sbin/nologin paloc \
    && mkdir -p /data /storage \
    && chown paloc:paloc /data /storage
USER paloc

ENV PATH="/app/.venv/bin:${PATH}" \
    PALOC_HOST=0.0.0.0 \
    PALOC_PORT=8000 \
    PALOC_DATA_DIR=/data \
    PALOC_STORAGE_ROOT=/storage \
    PALOC_WORKER_HEALTH_FILE=/tmp/paloc-worker-health
EXPOSE 8000
# a worker hands the run it is computing back to the queue on SIGTERM (docker stop)
STOPSIGNAL SIGTERM
ENTRYPOINT ["paloc"]
CMD ["serve", "--workers", "0"]
