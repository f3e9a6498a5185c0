# Diaphane with Docker Compose (the image is built from ./Dockerfile; rendering on
# Mesa's lavapipe, or on a GPU passed into the container).
#
#   POSTGRES_PASSWORD=… DIAPHANE_SITE=study.example.org docker compose up -d proxy
#                            Postgres, the server, and Caddy in front of it on :80/:443
#                            (TLS certificates from Let's Encrypt for DIAPHANE_SITE)
#   printf '%s\n' "$PASSWORD" | docker compose exec -T server diaphane admin create --email you@example.org --password-stdin
#   POSTGRES_PASSWORD=unused DIAPHANE_SITE=unused docker compose --profile sqlite up server-sqlite
#                            on SQLite, no Postgres, for a local try
#   POSTGRES_PASSWORD=unused DIAPHANE_SITE=unused docker compose run --rm --user "$(id -u):$(id -g)" gallery
#                            the effect gallery into ./out/gallery (as you, so that the
#                            files are yours)
#
# POSTGRES_PASSWORD and DIAPHANE_SITE are required by every command (Compose reads the
# whole file): a forgotten password stops Compose with an error rather than starting
# the database with a password everyone knows. For the SQLite profile and the tools,
# which use neither, any value does.
#
# The image runs as an unprivileged user (uid 10001) with a read-only root file system;
# data lives only in the named volumes (the database, the stimuli, uploaded models).
#
# The server is published on 127.0.0.1:8080 only: participants reach it through the
# proxy, which terminates TLS and appends the client's address to X-Forwarded-For. So
# the server runs with --trust-forwarded-for (the login and request limits count each
# participant's own address, not the proxy's: without it everyone behind the proxy
# shares one address, and the 101st login attempt of anyone locks out the rest) and
# --secure-cookies (cookies only over HTTPS). Do not publish 8080 on all interfaces
# with these flags: a client could then forge X-Forwarded-For.
#
# The demo study is imported and opened on the first start only when asked
# (DIAPHANE_DEMO=1); a demo that exists is never reopened. Several server processes may
# share the one Postgres database (assignment takes the study's row lock; tested with
# two processes): run more behind the proxy.
services:
  postgres:
    image: postgres:15
    environment:
      POSTGRES_USER: diaphane
      POSTGRES_DB: diaphane
      POSTGRES_PASSWORD: "${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD, the database password (required, never defaulted)}"
    volumes:
      - postgres-data:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U diaphane -d diaphane"]
      interval: 5s
      timeout: 5s
      retries: 30
    restart: unless-stopped

  server:
    build: .
    image: diaphane:latest
    depends_on:
      postgres:
        condition: service_healthy
    environment:
      DATABASE_URL: postgres://diaphane:${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD}@postgres:5432/diaphane
      # auto | cpu | gpu | <adapter name substring>; "auto" falls back to lavapipe.
      DIAPHANE_ADAPTER: auto
      # 1: import and open the demo study when it is not in the database yet.
      DIAPHANE_DEMO: ${DIAPHANE_DEMO:-0}
      RUST_LOG: diaphane=info
    ports:
      # Loopback only: the world comes in through the proxy.
      - "127.0.0.1:8080:8080"
    # The image runs as the unprivileged user diaphane (uid 10001); its root file system
    # is read-only, and it writes only to its volumes (and a small /tmp in memory for
    # the studio's 2.5D exports).
    read_only: true
    tmpfs:
      - /tmp:size=256m
    volumes:
      - stimuli:/data
      - uploads:/app/models/uploads
    entrypoint: ["/bin/sh", "-c"]
    command:
      - >-
        exec diaphane serve --addr 0.0.0.0:8080 --cache /data/stimuli --trust-forwarded-for --secure-cookies
    healthcheck:
      test: ["CMD", "curl", "-fsS", "http://127.0.0.1:8080/healthz"]
      interval: 10s
      timeout: 5s
      retries: 5
      start_period: 30s
    restart: unless-stopped

  # TLS and the client's address for the server: Caddy's reverse proxy appends
  # X-Forwarded-For and sets X-Forwarded-Proto.
  proxy:
    image: caddy:2
    depends_on:
      server:
        condition: service_healthy
    command: ["caddy", "reverse-proxy", "--from", "${DIAPHANE_SITE:?set DIAPHANE_SITE to the site's domain name}", "--to", "server:8080"]
    ports:
      - "80:80"
      - "443:443"
    volumes:
      - caddy-data:/data
    restart: unless-stopped

  # Profile "scale": two web servers that render nothing, one render worker (a GPU
  # passed through where there is one) and Postgres, behind Caddy, which balances the
  # two. Every stimulus is rendered once, by the worker, into the database's stimulus
  # store, which both web servers read (docs/study-server.md, "Deployment"):
  #   POSTGRES_PASSWORD=… DIAPHANE_SITE=study.example.org docker compose --profile scale up -d proxy-scale
  # and with the host's NVIDIA GPU for the worker (the NVIDIA container toolkit):
  #   … docker compose -f docker-compose.yml -f docker-compose.gpu.yml --profile scale up -d proxy-scale
  web-1:
    profiles: ["scale"]
    build: .
    image: diaphane:latest
    depends_on:
      postgres:
        condition: service_healthy
    environment: &web-environment
      DATABASE_URL: postgres://diaphane:${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD}@postgres:5432/diaphane
      DIAPHANE_DEMO: ${DIAPHANE_DEMO:-0}
      RUST_LOG: diaphane=info
    read_only: true
    tmpfs:
      - /tmp:size=256m
    volumes:
      - web-1-cache:/data
      # Uploaded models: the worker renders them, so all three share the volume.
      - uploads:/app/models/uploads
    entrypoint: ["/bin/sh", "-c"]
    command:
      - >-
        exec diaphane serve --addr 0.0.0.0:8080 --render remote --stimulus-store postgres --cache /data/stimuli --trust-forwarded-for --secure-cookies
    healthcheck: &web-healthcheck
      test: ["CMD", "curl", "-fsS", "http://127.0.0.1:8080/healthz"]
      interval: 10s
      timeout: 5s
      retries: 5
      start_period: 30s
    restart: unless-stopped

  web-2:
    profiles: ["scale"]
    build: .
    image: diaphane:latest
    depends_on:
      postgres:
        condition: service_healthy
    environment: *web-environment
    read_only: true
    tmpfs:
      - /tmp:size=256m
    volumes:
      - web-2-cache:/data
      - uploads:/app/models/uploads
    entrypoint: ["/bin/sh", "-c"]
    command:
      - >-
        exec diaphane serve --addr 0.0.0.0:8080 --render remote --stimulus-store postgres --cache /data/stimuli --trust-forwarded-for --secure-cookies
    healthcheck: *web-healthcheck
    restart: unless-stopped

  render-worker:
    profiles: ["scale"]
    build: .
    image: diaphane:latest
    depends_on:
      postgres:
        condition: service_healthy
    environment:
      DATABASE_URL: postgres://diaphane:${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD}@postgres:5432/diaphane
      # auto: a GPU passed into the container (docker-compose.gpu.yml), else lavapipe.
      DIAPHANE_ADAPTER: auto
      RUST_LOG: diaphane=info
    read_only: true
    tmpfs:
      - /tmp:size=256m
    volumes:
      - worker-cache:/data
      - uploads:/app/models/uploads
    entrypoint: ["/bin/sh", "-c"]
    command:
      - >-
        exec diaphane worker --stimulus-store postgres --cache /data/stimuli
    restart: unless-stopped

  proxy-scale:
    profiles: ["scale"]
    image: caddy:2
    depends_on:
      web-1:
        condition: service_healthy
      web-2:
        condition: service_healthy
    command: ["caddy", "reverse-proxy", "--from", "${DIAPHANE_SITE:?set DIAPHANE_SITE to the site's domain name}", "--to", "web-1:8080", "--to", "web-2:8080"]
    ports:
      - "80:80"
      - "443:443"
    volumes:
      - caddy-data:/data
    restart: unless-stopped

  server-sqlite:
    profiles: ["sqlite"]
    build: .
    image: diaphane:latest
    environment:
      DATABASE_URL: sqlite:///data/diaphane.db
      DIAPHANE_ADAPTER: auto
      DIAPHANE_DEMO: ${DIAPHANE_DEMO:-0}
      RUST_LOG: diaphane=info
    ports:
      # A local try on this machine, over plain HTTP: loopback only, no proxy.
      - "127.0.0.1:8080:8080"
    read_only: true
    tmpfs:
      - /tmp:size=256m
    volumes:
      - sqlite-data:/data
      - uploads:/app/models/uploads
    entrypoint: ["/bin/sh", "-c"]
    command:
      - >-
        exec diaphane serve --addr 0.0.0.0:8080 --cache /data/stimuli
    healthcheck:
      test: ["CMD", "curl", "-fsS", "http://127.0.0.1:8080/healthz"]
      interval: 10s
      timeout: 5s
      retries: 5
      start_period: 30s

  gallery:
    profiles: ["tools"]
    build: .
    image: diaphane:latest
    environment:
      DIAPHANE_ADAPTER: auto
      RUST_LOG: diaphane=info
    volumes:
      - ./out:/out
    command: ["gallery", "--scenes", "examples/scenes", "--out", "/out/gallery"]

volumes:
  postgres-data:
  uploads:
  web-1-cache:
  web-2-cache:
  worker-cache:
  stimuli:
  sqlite-data:
  caddy-data:
