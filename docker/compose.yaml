# PALoc-GT deployment: API, N workers, PostgreSQL, Redis, one shared artifact volume.
#
#   cp docker/.env.example docker/.env        # then set the two passwords at least
#   docker compose -f docker/compose.yaml up -d --build --scale worker=4
#   open http://127.0.0.1:8000 and sign in as PALOC_ADMIN_USERNAME / PALOC_ADMIN_PASSWORD
#
# Configuration is by environment variables only (docker/.env, or the shell); every one is
# documented in docs/deployment.md. Workers on other machines run the same image (or
# `paloc worker`) with the same PALOC_DATABASE_URL, PALOC_REDIS_URL and the shared storage
# mounted at the same PALOC_STORAGE_ROOT.
x-paloc-image: &paloc-image
  build:
    context: ..
    dockerfile: docker/Dockerfile
    args:
      # a Debian 12 image with python3.11; scripts/docker-local-images.sh makes one locally
      BASE: ${PALOC_BASE_IMAGE:-python:3.11-slim-bookworm}
  image: ${PALOC_IMAGE:-paloc-gt:latest}

x-paloc-env: &paloc-env
  PALOC_DATABASE_URL: postgresql://${POSTGRES_USER:-paloc}:${POSTGRES_PASSWORD:-paloc}@postgres:5432/${POSTGRES_DB:-paloc}
  PALOC_REDIS_URL: redis://redis:6379/0
  PALOC_STORAGE_ROOT: /storage
  PALOC_QUEUE_NAME: ${PALOC_QUEUE_NAME:-paloc}
  PALOC_LOG_FORMAT: ${PALOC_LOG_FORMAT:-json}
  PALOC_LOG_LEVEL: ${PALOC_LOG_LEVEL:-info}
  PALOC_MAX_UPLOAD_BYTES: ${PALOC_MAX_UPLOAD_BYTES:-68719476736}
  PALOC_MAX_SMALL_UPLOAD_BYTES: ${PALOC_MAX_SMALL_UPLOAD_BYTES:-268435456}
  PALOC_HEARTBEAT_SECONDS: ${PALOC_HEARTBEAT_SECONDS:-2}
  PALOC_STALE_AFTER_SECONDS: ${PALOC_STALE_AFTER_SECONDS:-30}
  PALOC_REAPER_SECONDS: ${PALOC_REAPER_SECONDS:-5}
  PALOC_MAX_ATTEMPTS: ${PALOC_MAX_ATTEMPTS:-3}
  PALOC_ENGINE: ${PALOC_ENGINE:-paloc.engine.pipeline:run}

services:
  postgres:
    image: ${POSTGRES_IMAGE:-postgres:16-bookworm}
    environment:
      POSTGRES_USER: ${POSTGRES_USER:-paloc}
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:-paloc}
      POSTGRES_DB: ${POSTGRES_DB:-paloc}
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U \"$${POSTGRES_USER}\" -d \"$${POSTGRES_DB}\""]
      interval: 5s
      timeout: 5s
      retries: 10
      start_period: 10s
    restart: unless-stopped

  redis:
    image: ${REDIS_IMAGE:-redis:7-bookworm}
    command: ["redis-server", "--appendonly", "yes"]
    volumes:
      - redisdata:/data
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 3s
      retries: 10
    restart: unless-stopped

  api:
    <<: *paloc-image
    command: ["serve", "--workers", "0"]
    environment:
      <<: *paloc-env
      PALOC_HOST: 0.0.0.0
      PALOC_PORT: "8000"
      PALOC_FORWARDED_ALLOW_IPS: ${PALOC_FORWARDED_ALLOW_IPS:-}
      PALOC_CORS_ORIGINS: ${PALOC_CORS_ORIGINS:-[]}
      # the first admin, created at the first start (empty: none; use `run --rm api admin ...`)
      PALOC_ADMIN_USERNAME: ${PALOC_ADMIN_USERNAME:-}
      PALOC_ADMIN_PASSWORD: ${PALOC_ADMIN_PASSWORD:-}
    ports:
      - "${PALOC_PUBLISH:-127.0.0.1:8000}:8000"
    volumes:
      - storage:/storage
      - apidata:/data
    # timeouts leave room for a busy host: on 2 cores at load 17 a Python start took 13 s
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=20)"]
      interval: 10s
      timeout: 30s
      retries: 5
      start_period: 60s
    depends_on:
      postgres:
        condition: service_healthy
      redis:
        condition: service_healthy
    restart: unless-stopped

  worker:
    <<: *paloc-image
    command: ["worker"]
    environment:
      <<: *paloc-env
      PALOC_WORKER_CONCURRENCY: ${PALOC_WORKER_CONCURRENCY:-1}
      PALOC_WORKER_HEALTH_FILE: /tmp/paloc-worker-health
      # each prior map's structure, built once and shared by the workers (docs/engine.md)
      PALOC_MAP_CACHE: /storage/map-cache
    volumes:
      - storage:/storage
    deploy:
      replicas: ${PALOC_WORKERS:-2}
    # SIGTERM hands the run in progress back to the queue at once (attempt outcome "lost")
    stop_signal: SIGTERM
    stop_grace_period: 30s
    healthcheck:
      test: ["CMD", "paloc", "worker", "--healthcheck"]
      interval: 10s
      timeout: 30s
      retries: 3
      start_period: 60s
    depends_on:
      postgres:
        condition: service_healthy
      redis:
        condition: service_healthy
      api:
        condition: service_healthy
    restart: unless-stopped

volumes:
  storage:
  apidata:
  pgdata:
  redisdata:
