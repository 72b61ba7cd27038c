# Labelling workers on another machine: they need only the Redis of the machine that runs
# compose.yaml (host name or IP, and its password). No data volume: chunk jobs take the
# scene from Redis and put the partial label back; the store-side worker there persists it.
#
#   cd docker
#   printf 'ERS_REDIS_HOST=%s\nERS_REDIS_PASSWORD=%s\n' redis-host.example "the password" > .env
#   docker compose -f compose.worker.yaml up -d --scale labeller="$(nproc)"
#
# The image must be on this machine first (docker/README.md: docker save | ssh | docker load).
name: ers-workers

services:
  labeller:
    image: "ers-placement:${ERS_VERSION:-0.1.0}"
    command: ["ers-worker", "--processes", "1", "--queues", "ers-label"]
    environment:
      ERS_REDIS_URL: "redis://:${ERS_REDIS_PASSWORD:?set ERS_REDIS_PASSWORD in .env}@${ERS_REDIS_HOST:?set ERS_REDIS_HOST in .env}:${ERS_REDIS_PORT:-6379}/0"
      ERS_CACHE_DIR: /tmp/ers-cache
    deploy:
      replicas: 2
    stop_grace_period: 60s  # a worker finishes its current chunk on SIGTERM
    restart: unless-stopped
