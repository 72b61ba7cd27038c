# Redis (append-only), the API and N workers sharing one data volume.
#
#   cd docker
#   printf 'ERS_REDIS_PASSWORD=%s\nERS_ADMIN_TOKEN=%s\n' "$(openssl rand -hex 24)" "$(openssl rand -hex 24)" > .env
#   docker compose up --build --scale worker=4
#
# See README.md beside this file for scaling and for several machines.
name: ers

x-ers-env: &ers-env
  ERS_DATA_DIR: /data
  ERS_DATASETS_DIR: /app/datasets
  ERS_CACHE_DIR: /data/cache
  ERS_REDIS_URL: "redis://:${ERS_REDIS_PASSWORD:?set ERS_REDIS_PASSWORD in docker/.env}@redis:6379/0"

services:
  redis:
    image: redis:7-alpine
    command:
      - redis-server
      - --appendonly
      - "yes"
      - --requirepass
      - "${ERS_REDIS_PASSWORD:?set ERS_REDIS_PASSWORD in docker/.env}"
    environment:
      REDISCLI_AUTH: "${ERS_REDIS_PASSWORD}"
    volumes:
      - redis-data:/data
    healthcheck:
      test: ["CMD-SHELL", "redis-cli ping | grep -q PONG"]
      interval: 5s
      timeout: 3s
      retries: 10
    restart: unless-stopped

  api:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: ers-placement:latest
    command: ["ers-serve", "--host", "0.0.0.0", "--port", "8000", "--processes", "0"]
    environment:
      <<: *ers-env
      ERS_ADMIN_TOKEN: "${ERS_ADMIN_TOKEN:-}"
    ports:
      - "127.0.0.1:8000:8000"
    volumes:
      - ers-data:/data
    depends_on:
      redis:
        condition: service_healthy
    healthcheck:
      test:
        - CMD
        - python
        - -c
        - "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=3)"
      interval: 10s
      timeout: 5s
      retries: 5
      start_period: 300s  # the first start trains the first model
    restart: unless-stopped

  worker:
    image: ers-placement:latest
    command: ["ers-worker", "--processes", "1"]
    environment:
      <<: *ers-env
    volumes:
      - ers-data:/data
    depends_on:
      redis:
        condition: service_healthy
      api:
        condition: service_started
    deploy:
      replicas: 2
    stop_grace_period: 60s  # a worker finishes its current chunk on SIGTERM
    restart: unless-stopped

volumes:
  redis-data:
  ers-data:
