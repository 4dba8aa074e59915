# syntax=docker/dockerfile:1
# One image for the API and the workers. It is built by the README's own installer
# (scripts/install.sh): the same Debian packages (scripts/system-packages.txt) and the same
# pip install, so the image and a hand-made machine cannot drift apart.
#
#   docker compose -f docker/compose.yaml build        (context: the repository root)
#   docker run --rm paloc-gt:latest version
FROM python:3.11-slim-bookworm

# optional dependency groups: the service's (server) always, e.g. --build-arg
# PALOC_EXTRAS=server,test for the test tools too
ARG PALOC_EXTRAS="server"
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    MPLBACKEND=Agg

WORKDIR /app
COPY pyproject.toml README.md ./
COPY scripts/ scripts/
COPY worker/ worker/
COPY server/ server/
RUN PALOC_EXTRAS="${PALOC_EXTRAS}" PYTHON=python3.11 bash scripts/install.sh \
    && rm -rf /var/lib/apt/lists/* /root/.cache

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
