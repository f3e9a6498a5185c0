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
ENV RUST_LOG=diaphane=info
ENTRYPOINT ["diaphane"]
CMD ["gallery", "--scenes", "examples/scenes", "--out", "/out/gallery"]
