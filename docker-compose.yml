# Diaphane with Docker Compose (the image is built from ./Dockerfile; rendering on
# Mesa's lavapipe, or on a GPU passed into the container).
#
#   POSTGRES_PASSWORD=… docker compose up -d server      Postgres + the server on :8080
#   printf '%s\n' "$PASSWORD" | docker compose exec -T server diaphane admin create --email you@example.org --password-stdin
#   docker compose --profile sqlite up server-sqlite     the same on SQLite, no Postgres
#   docker compose run --rm gallery                      the effect gallery into ./out/gallery
#
# The server imports and opens the demo study on start (skipped when it exists). Several
# server processes may share the one Postgres database (assignment takes the study's row
# lock; tested with two processes): run more behind a reverse proxy, which should also
# terminate TLS and send X-Forwarded-Proto, so that cookies are marked Secure.
services:
  postgres:
    image: postgres:15
    environment:
      POSTGRES_USER: diaphane
      POSTGRES_DB: diaphane
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:-change-me}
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
      DATABASE_URL: postgres://diaphane:${POSTGRES_PASSWORD:-change-me}@postgres:5432/diaphane
      # auto | cpu | gpu | <adapter name substring>; "auto" falls back to lavapipe.
      DIAPHANE_ADAPTER: auto
      RUST_LOG: diaphane=info
    ports:
      - "8080:8080"
    volumes:
      - stimuli:/data
    entrypoint: ["/bin/sh", "-c"]
    command:
      - >-
        diaphane study import studies/demo --skip-existing &&
        diaphane study open demo &&
        exec diaphane serve --addr 0.0.0.0:8080 --cache /data/stimuli
    healthcheck:
      test: ["CMD", "curl", "-fsS", "http://127.0.0.1:8080/healthz"]
      interval: 10s
      timeout: 5s
      retries: 5
      start_period: 30s
    restart: unless-stopped

  server-sqlite:
    profiles: ["sqlite"]
    build: .
    image: diaphane:latest
    environment:
      DATABASE_URL: sqlite:///data/diaphane.db
      DIAPHANE_ADAPTER: auto
      RUST_LOG: diaphane=info
    ports:
      - "8080:8080"
    volumes:
      - sqlite-data:/data
    entrypoint: ["/bin/sh", "-c"]
    command:
      - >-
        diaphane study import studies/demo --skip-existing &&
        diaphane study open demo &&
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
  stimuli:
  sqlite-data:
