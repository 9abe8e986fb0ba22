# syntax=docker/dockerfile:1
# The `atoc` binary in a slim Debian image, run as a non-root user. Build from the repository root:
#   docker build -f deploy/Dockerfile -t atoc .
# (docker compose does this for the learner and actor services). Credentials and TLS keys are
# never part of the image: deploy/Dockerfile.dockerignore keeps deploy/secrets/ out of the build
# context, and the services get them at run time as compose secrets.
ARG DEBIAN_RELEASE=trixie

FROM rust:1.95-${DEBIAN_RELEASE} AS build
WORKDIR /src
COPY . .
# Cache mounts keep the crate registry and incremental artefacts between image builds; the binary
# is copied out because the target cache is not part of the layer.
RUN --mount=type=cache,target=/usr/local/cargo/registry \
    --mount=type=cache,target=/src/target \
    cargo build --release --locked -p atoc-cli --bin atoc \
    && install -m 0755 target/release/atoc /usr/local/bin/atoc

FROM debian:${DEBIAN_RELEASE}-slim
RUN groupadd --system --gid 10001 atoc \
    && useradd --system --uid 10001 --gid atoc --home-dir /atoc --shell /usr/sbin/nologin atoc \
    && mkdir -p /atoc/runs \
    && chown -R atoc:atoc /atoc
COPY --from=build /usr/local/bin/atoc /usr/local/bin/atoc
COPY deploy/docker-entrypoint.sh /usr/local/bin/atoc-entrypoint
# Zenoh configs ship in the image so it runs without mounts; compose mounts the repository's
# deploy/zenoh over them, so edits need no rebuild.
COPY deploy/zenoh/ /atoc/deploy/zenoh/
USER atoc
WORKDIR /atoc
# A new named volume on /atoc/runs starts as a copy of this directory, owned by atoc.
VOLUME ["/atoc/runs"]
# 7447: only when a learner runs in peer mode and listens (the compose demo goes through the router).
EXPOSE 7447
ENV RUST_LOG=info,zenoh=warn
ENTRYPOINT ["atoc-entrypoint"]
CMD ["--help"]
