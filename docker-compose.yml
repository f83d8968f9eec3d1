# navstudy scaled out: the API (+ participant scene) with no workers of its own, training workers
# (scale them: `docker-compose up -d --scale worker=4`), Redis for the queue, PostgreSQL for
# everything else (checkpoints and policy files included: workers share no filesystem).
#   docker-compose up -d                       CPU workers
#   docker-compose --profile gpu up -d         plus one GPU worker (see README, "A GPU worker")
# Secrets: set POSTGRES_PASSWORD in the environment or an .env file beside this one.
version: "3.8"

x-navstudy-env: &navstudy-env
  NAVSTUDY_DATABASE_URL: "postgresql+psycopg://navstudy:${POSTGRES_PASSWORD:-navstudy}@postgres:5432/navstudy"
  NAVSTUDY_REDIS_URL: "redis://redis:6379/0"
  NAVSTUDY_DATA_DIR: /data
  NAVSTUDY_PUBLIC_URL: "${NAVSTUDY_PUBLIC_URL:-http://127.0.0.1:8000}"
  NAVSTUDY_SCENE_URL: "${NAVSTUDY_SCENE_URL:-http://127.0.0.1:8080}"

x-worker-health: &worker-health
  # a worker is alive when it reaches its queue and its database
  test: ["CMD", "python", "-c", "import os, redis, sqlalchemy as sa; redis.Redis.from_url(os.environ['NAVSTUDY_REDIS_URL']).ping(); sa.create_engine(os.environ['NAVSTUDY_DATABASE_URL']).connect().close()"]
  interval: 30s
  timeout: 10s
  retries: 3
  start_period: 30s

services:
  postgres:
    image: postgres:15
    environment:
      POSTGRES_USER: navstudy
      POSTGRES_PASSWORD: "${POSTGRES_PASSWORD:-navstudy}"
      POSTGRES_DB: navstudy
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U navstudy -d navstudy"]
      interval: 10s
      timeout: 5s
      retries: 5
    restart: unless-stopped

  redis:
    image: redis:7
    command: ["redis-server", "--appendonly", "yes"]  # queued jobs survive a restart
    volumes:
      - redisdata:/data
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 10s
      timeout: 5s
      retries: 5
    restart: unless-stopped

  api:
    build: .
    image: navstudy:latest
    # no embedded workers: trainings run in the worker service; --create-db on the first start
    command: ["navstudy", "serve", "--host", "0.0.0.0", "--port", "8000", "--workers", "0",
              "--scene-host", "0.0.0.0", "--scene-port", "8080", "--create-db"]
    environment: *navstudy-env
    ports:
      - "8000:8000"
      - "8080:8080"
    volumes:
      - apidata:/data  # a cache of policy files fetched from the database, and logs
    depends_on:
      postgres:
        condition: service_healthy
      redis:
        condition: service_healthy
    healthcheck:
      # liveness only: the API has no workers of its own (/readyz reports theirs)
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=4)"]
      interval: 30s
      timeout: 5s
      retries: 3
      start_period: 60s
    restart: unless-stopped

  worker:
    image: navstudy:latest
    command: ["navstudy", "worker", "--threads", "1"]
    environment: *navstudy-env
    # no volume: /data is scratch for the running job; what must last is in PostgreSQL
    depends_on:
      api:
        condition: service_healthy  # the API has migrated the database
    healthcheck: *worker-health
    restart: unless-stopped

  worker-gpu:
    profiles: ["gpu"]
    build:
      context: .
      args:
        TORCH_INDEX: https://download.pytorch.org/whl/cu128
    image: navstudy-gpu:latest
    command: ["navstudy", "worker", "--threads", "4"]
    environment: *navstudy-env
    depends_on:
      api:
        condition: service_healthy
    healthcheck: *worker-health
    deploy:
      resources:
        reservations:
          devices:
            - driver: nvidia
              count: 1
              capabilities: [gpu]
    restart: unless-stopped

volumes:
  pgdata:
  redisdata:
  apidata:
