# The campaign container: the marineblue binary, Mesa's software Vulkan
# (lavapipe: the camera renders on any CPU node), the scenes and campaigns.
#
#   docker build -f tools/k8s/Dockerfile -t marineblue:latest .
#   docker run --rm -v $PWD/out:/results marineblue:latest \
#       campaign campaigns/nightly.toml --out /results/nightly
FROM rust:1-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release --locked && strip target/release/marineblue

FROM debian:bookworm-slim
RUN apt-get update \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
      mesa-vulkan-drivers libvulkan1 ca-certificates \
 && rm -rf /var/lib/apt/lists/*
WORKDIR /opt/marineblue
COPY --from=build /src/target/release/marineblue /usr/local/bin/marineblue
COPY scenes scenes
COPY campaigns campaigns
COPY tests/data tests/data
ENTRYPOINT ["marineblue"]
