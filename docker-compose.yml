# `docker compose run --rm gallery` builds the image from ./Dockerfile and renders the
# example gallery into ./out/gallery on the host (CPU rendering with lavapipe).
# The study server and its Postgres database join this file with issue 5/8.
services:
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
