# forcegrasp with a shared Redis queue: one API container, N worker containers, Redis.
#
#   docker compose -f deploy/compose.yaml up --build --scale worker=4
#
# The API runs no local worker (FORCEGRASP_WORKERS=0); every worker container runs
# `forcegrasp worker`, one job at a time per process. Jobs and results live in Redis.
name: forcegrasp

x-forcegrasp-env: &fg-env
  FORCEGRASP_REDIS_URL: redis://redis:6379/0
  FORCEGRASP_DATA_DIR: /data
  FORCEGRASP_TORCH_THREADS: "1"
  FORCEGRASP_API_KEYS: ${FORCEGRASP_API_KEYS:-}
  FORCEGRASP_MAX_UPLOAD_MB: ${FORCEGRASP_MAX_UPLOAD_MB:-50}
  FORCEGRASP_QUEUE_MAX: ${FORCEGRASP_QUEUE_MAX:-100}

services:
  api:
    build:
      context: ..
      dockerfile: deploy/Dockerfile
    image: forcegrasp:cpu
    command: ["serve", "--host", "0.0.0.0", "--port", "8000", "--workers", "0"]
    environment:
      <<: *fg-env
      FORCEGRASP_WORKERS: "0"
    ports:
      - "8000:8000"
    volumes:
      - api-data:/data
    depends_on:
      redis:
        condition: service_healthy
    restart: unless-stopped

  worker:
    image: forcegrasp:cpu
    command: ["worker", "--workers", "1"]
    environment:
      <<: *fg-env
    volumes:
      - worker-data:/data
    depends_on:
      redis:
        condition: service_healthy
    deploy:
      replicas: 2
    healthcheck:
      disable: true
    restart: unless-stopped

  redis:
    image: redis:7
    command: ["redis-server", "--appendonly", "yes"]
    volumes:
      - redis-data:/data
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 3s
      retries: 10
    restart: unless-stopped

volumes:
  api-data:
  worker-data:
  redis-data:
