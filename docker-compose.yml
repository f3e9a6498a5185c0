# `docker compose run --rm gallery` builds the image from ./Dockerfile and renders the
# example gallery into ./out/gallery on the host (CPU rendering with lavapipe).
# `docker compose up server` serves the demo study on http://localhost:8080/s/demo
# (SQLite in the volume diaphane-data). Postgres joins this file with issue 8.
services:
  server:
    build: .
    image: diaphane:latest
    environment:
      DIAPHANE_ADAPTER: auto
      RUST_LOG: diaphane=info
      DATABASE_URL: sqlite:///data/diaphane.db
    ports:
      - "8080:8080"
    volumes:
      - diaphane-data:/data
    entrypoint: ["/bin/sh", "-c"]
    command:
      - >-
        diaphane study import studies/demo --skip-existing &&
        diaphane study open demo &&
        exec diaphane serve --addr 0.0.0.0:8080 --cache /data/stimuli
  gallery:
    build: .
    image: diaphane:latest
    environment:
      # auto | cpu | gpu | <adapter name substring>; "auto" falls back to lavapipe.
      DIAPHANE_ADAPTER: auto
      RUST_LOG: diaphane=info
    volumes:
      - ./out:/out
    command: ["gallery", "--scenes", "examples/scenes", "--out", "/out/gallery"]

volumes:
  diaphane-data:
