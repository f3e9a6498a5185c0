# Diaphane in a container: build with the Rust toolchain, run on Debian with Mesa's
# lavapipe so that rendering works without a GPU.
FROM rust:1.95-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release --locked -p diaphane

FROM debian:bookworm-slim
# curl: the compose file's health check.
RUN apt-get update \
 && apt-get install -y --no-install-recommends mesa-vulkan-drivers libvulkan1 ca-certificates curl \
 && rm -rf /var/lib/apt/lists/*
WORKDIR /app
COPY --from=build /src/target/release/diaphane /usr/local/bin/diaphane
COPY models ./models
COPY examples ./examples
COPY studies ./studies
COPY tests/fixtures ./tests/fixtures
# Generate the models that are not committed (hiv-protease.obj) into the image.
RUN diaphane models build
# The server runs as an unprivileged user that owns nothing in the image: the image's
# files are read-only to it (the compose file also mounts the root file system
# read-only), and it writes only to the volumes made for data: /data (the SQLite
# database, the stimulus cache) and /app/models/uploads (models uploaded on the
# dashboard). The directories are made here, owned by the user, so that a fresh named
# volume mounted on them inherits that owner.
RUN groupadd --system --gid 10001 diaphane \
 && useradd --system --uid 10001 --gid diaphane --home-dir /data --no-create-home --shell /usr/sbin/nologin diaphane \
 && mkdir -p /data /app/models/uploads /out \
 && chown diaphane:diaphane /data /app/models/uploads /out
USER 10001:10001
ENV RUST_LOG=diaphane=info
ENTRYPOINT ["diaphane"]
CMD ["gallery", "--scenes", "examples/scenes", "--out", "/out/gallery"]
