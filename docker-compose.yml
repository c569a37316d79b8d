# docker-compose.yml: a two-node gestus cluster on one Docker host. NATS with
# JetStream (the cluster's directory and the frames between nodes), gestus
# nodes `a` and `b` built from the Dockerfile, and nginx (deploy/nginx.conf)
# in front on port 8040, round-robin over both nodes. docs/deploy.md says how
# to run it, what each part does and what was checked: this file was parsed
# (`docker-compose config`), never run, as no Docker engine runs where gestus
# is developed.
#
#   docker compose up --build -d
#   curl http://127.0.0.1:8040/healthz

x-gestus: &gestus
  build: .
  image: gestus:local
  # Only the order of starting: a node that finds no NATS yet starts
  # degraded and joins when NATS answers.
  depends_on:
    - nats
  environment: &gestus-env
    GESTUS_NATS: nats://nats:4222
    # Every client reaches a node through `lb`, so every connection has the
    # proxy's address; the per-address limit is nginx's (deploy/nginx.conf).
    GESTUS_MAX_CONNECTIONS_PER_IP: "0"
    # Passed on from the shell when set there (GESTUS_TOKEN=… docker compose
    # up), absent otherwise: no token, no admin routes.
    GESTUS_TOKEN:
    GESTUS_ADMIN_TOKEN:
  healthcheck:
    # 200 for "ok" and for "degraded: …" (NATS unreachable): a node that lost
    # NATS still serves its own sessions, so it stays healthy.
    test: ["CMD", "curl", "-fsS", "http://127.0.0.1:8040/healthz"]
    interval: 5s
    timeout: 3s
    retries: 3
    start_period: 5s
  # docker stop sends SIGTERM, then SIGKILL after this; it must exceed
  # [server] shutdown_deadline_s (5 s by default), the drain.
  stop_grace_period: 10s
  restart: unless-stopped

services:
  nats:
    image: nats:2.10
    # -js: JetStream, which the directory's key-value buckets need (memory
    # storage: nothing is written to disk). -m 8222: the monitoring port.
    command: ["-js", "-m", "8222"]
    ports:
      - "127.0.0.1:8222:8222"
    restart: unless-stopped

  gestus-a:
    <<: *gestus
    command: ["gestus", "serve", "--listen", "0.0.0.0:8040"]
    environment:
      <<: *gestus-env
      GESTUS_NODE: a
    # Each node also on its own port, to reach one node past the balancer
    # (metrics, or a subscriber on the other node than its stream's).
    ports:
      - "127.0.0.1:8041:8040"

  gestus-b:
    <<: *gestus
    command: ["gestus", "serve", "--listen", "0.0.0.0:8040"]
    environment:
      <<: *gestus-env
      GESTUS_NODE: b
    ports:
      - "127.0.0.1:8042:8040"

  lb:
    image: nginx:1.28
    volumes:
      - ./deploy/nginx.conf:/etc/nginx/nginx.conf:ro
    # 127.0.0.1 only, as gestus's own default listen address; write
    # "8040:8040" to take connections from other machines (and put TLS in
    # front first: docs/security.md).
    ports:
      - "127.0.0.1:8040:8040"
    depends_on:
      # nginx resolves the node names when it starts, so it starts after them.
      gestus-a:
        condition: service_healthy
      gestus-b:
        condition: service_healthy
    restart: unless-stopped
