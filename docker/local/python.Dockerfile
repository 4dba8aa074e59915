# Stand-in for python:3.11-slim-bookworm (scripts/docker-local-images.sh): Debian 12's own
# python3.11 with its venv module, which is all docker/Dockerfile needs of its base.
ARG BASE
FROM ${BASE}
RUN apt-get update -q \
    && DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends \
       python3.11 python3.11-venv \
    && rm -rf /var/lib/apt/lists/*
CMD ["python3.11"]
