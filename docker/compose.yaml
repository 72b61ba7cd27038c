# The machine that owns the data: Redis (append-only, password, published for the worker
# machines), the API, and the store-side worker (merges labels into /data, retrains), all
# sharing one data volume. Labelling workers: here (`labeller`) and on any other machine
# with compose.worker.yaml.
#
#   cd docker
#   printf 'ERS_REDIS_PASSWORD=%s\nERS_ADMIN_TOKEN=%s\n' "$(openssl rand -hex 24)" "$(openssl rand -hex 24)" > .env
#   docker compose up --build -d
#
# .env is never committed (it is in .gitignore). See README.md beside this file.
name: ers

x-ers-image: &ers-image
  image: "ers-placement:${ERS_VERSION:-0.1.0}"

x-ers-env: &ers-env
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
    ports:
      # the worker machines connect here; open this port to them only (firewall), or
      # set ERS_REDIS_PUBLISH=127.0.0.1:6379 to keep Redis on this machine
      - "${ERS_REDIS_PUBLISH:-6379}:6379"
    volumes:
      - redis-data:/data
    healthcheck:
      test: ["CMD-SHELL", "redis-cli ping | grep -q PONG"]
      interval: 5s
      timeout: 3s
      retries: 10
    restart: unless-stopped

  api:
    <<: *ers-image
    build:
      context: ..
      dockerfile: docker/Dockerfile
      args:
        ERS_VERSION: "${ERS_VERSION:-0.1.0}"
    command: ["ers-serve", "--host", "0.0.0.0", "--port", "8000", "--processes", "0"]
    environment:
      <<: *ers-env
      ERS_DATA_DIR: /data
      ERS_DATASETS_DIR: /app/datasets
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

  store-worker:
    # merges finished labels into /data/labels and retrains into /data/models: it must see
    # the API's data volume; it labels too when no merge or retrain is waiting
    <<: *ers-image
    command: ["ers-worker", "--processes", "1", "--queues", "ers-store,ers-label"]
    environment:
      <<: *ers-env
      ERS_DATA_DIR: /data
      ERS_DATASETS_DIR: /app/datasets
    volumes:
      - ers-data:/data
    depends_on:
      redis:
        condition: service_healthy
      api:
        condition: service_started
    stop_grace_period: 60s  # a worker finishes its current job on SIGTERM
    restart: unless-stopped

  labeller:
    # stateless: Redis is all it needs (scenes in, partial labels out)
    <<: *ers-image
    command: ["ers-worker", "--processes", "1", "--queues", "ers-label"]
    environment:
      ERS_REDIS_URL: "redis://:${ERS_REDIS_PASSWORD:?set ERS_REDIS_PASSWORD in docker/.env}@redis:6379/0"
      ERS_CACHE_DIR: /tmp/ers-cache
    depends_on:
      redis:
        condition: service_healthy
    deploy:
      replicas: 1
    stop_grace_period: 60s
    restart: unless-stopped

volumes:
  redis-data:
  ers-data:
