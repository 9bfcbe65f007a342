# The whole service: redis (persistent), api, worker (scalable), viewer.
#
#   docker compose up --build                     # redis, api on :8000, one worker, viewer on :8080
#   docker compose up --build --scale worker=4    # four workers (each runs 2 jobs at once)
#
# Settings come from the environment (docs/operations.md); ROVERPATH_API_KEYS,
# ROVERPATH_CORS_ORIGINS, ROVERPATH_TRUSTED_PROXIES and ROVERPATH_VIEWER_API_KEY pass through
# from the shell. `roverpath serve` applies the limits on slow and abusive clients (h11, head
# size and time, keep-alive, body-read timeout, connection cap) and believes no forwarded
# header unless ROVERPATH_TRUSTED_PROXIES names the proxy. Scaling out to more machines means more
# workers pointed at the same Redis (REDIS_URL).
name: roverpath

x-roverpath: &roverpath
  build: .
  image: roverpath:latest
  environment:
    REDIS_URL: redis://redis:6379/0
    ROVERPATH_API_KEYS: ${ROVERPATH_API_KEYS:-}
    ROVERPATH_CORS_ORIGINS: ${ROVERPATH_CORS_ORIGINS:-}
    ROVERPATH_STORAGE_QUOTA_BYTES: ${ROVERPATH_STORAGE_QUOTA_BYTES:-1073741824}
    # the proxy in front of the api, when there is one (its forwarded headers are believed)
    ROVERPATH_TRUSTED_PROXIES: ${ROVERPATH_TRUSTED_PROXIES:-}
    # the key the viewer sends when the API has keys
    ROVERPATH_VIEWER_API_KEY: ${ROVERPATH_VIEWER_API_KEY:-}
  depends_on:
    redis:
      condition: service_healthy
  restart: unless-stopped

services:
  redis:
    image: redis:7.2-alpine
    # persistence on: append-only file (fsync every second) plus a snapshot every 5 minutes;
    # a memory limit (ROVERPATH_REDIS_MAXMEMORY from the shell, 2gb by default) with noeviction:
    # when full, Redis refuses writes (the API answers 503) instead of dropping users' data
    command:
      - redis-server
      - --appendonly
      - "yes"
      - --appendfsync
      - everysec
      - --save
      - "300 1"
      - --maxmemory
      - ${ROVERPATH_REDIS_MAXMEMORY:-2gb}
      - --maxmemory-policy
      - noeviction
    volumes:
      - redis-data:/data
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 3s
      retries: 10
    restart: unless-stopped

  api:
    <<: *roverpath
    command: ["roverpath", "serve", "--host", "0.0.0.0", "--port", "8000", "--workers", "2"]
    ports:
      - "8000:8000"

  worker:
    <<: *roverpath
    # no ports and no container name, so `--scale worker=N` can start N of them
    command: ["roverpath", "worker", "--concurrency", "2"]
    # on one host, the jobs give way to the api: inside the container they run under SCHED_BATCH
    # at niceness 19 (ROVERPATH_WORKER_CPU_POLICY, ROVERPATH_WORKER_NICE), but each container is
    # a CPU group of its own, weighed against the api's group by its weight; 64 against 1024
    cpu_shares: 64
    # healthy while this container's worker has a live heartbeat in Redis
    healthcheck:
      test: ["CMD", "roverpath", "health", "worker"]
      interval: 15s
      timeout: 5s
      start_period: 30s
      retries: 3
    # a worker finishes (or hands back) its running jobs on SIGTERM
    stop_grace_period: 60s

  viewer:
    <<: *roverpath
    # inside the container it must listen on all interfaces; publish it on localhost only
    command: ["roverpath", "viewer", "--host", "0.0.0.0", "--port", "8080", "--api", "http://api:8000"]
    ports:
      - "127.0.0.1:8080:8080"
    healthcheck:
      test: ["CMD", "roverpath", "health", "viewer"]
      interval: 15s
      timeout: 5s
      start_period: 30s
      retries: 3

volumes:
  redis-data:
