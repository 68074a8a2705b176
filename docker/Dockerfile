# syntax=docker/dockerfile:1
# The orchard map service in a small image. Build from the repository root:
#   docker build -f docker/Dockerfile -t orchard-map .
# or run it with docker/compose.yaml (see the README's Docker section).
# Not built in CI: this machine kind runs no Docker engine; hadolint checks it.

# Build: the release binary with Rerun recordings. Trixie here and in the
# runtime image, so the binary's glibc matches.
FROM rust:1.95-trixie AS build
WORKDIR /src
COPY . .
# BuildKit caches keep the registry and target between builds; the binary is
# copied out of the cached target in the same step.
RUN --mount=type=cache,target=/usr/local/cargo/registry \
    --mount=type=cache,target=/src/target \
    cargo build --release --locked --features rerun -p orchard-server \
    && install -m 0755 target/release/orchard /usr/local/bin/orchard

# Runtime: the binary alone (SQLite and the detector weights are built in),
# run by an unprivileged user; the data folder is a volume.
FROM debian:trixie-slim
RUN groupadd --system --gid 10001 orchard \
    && useradd --system --uid 10001 --gid orchard --home-dir /data --no-create-home --shell /usr/sbin/nologin orchard \
    && mkdir /data \
    && chown orchard:orchard /data
COPY --from=build /usr/local/bin/orchard /usr/local/bin/orchard
ENV ORCHARD_DATA_DIR=/data \
    ORCHARD_BIND=0.0.0.0:8080
VOLUME ["/data"]
EXPOSE 8080
USER 10001:10001
WORKDIR /data
# `orchard healthcheck` asks ORCHARD_BIND's port on loopback for /healthz.
HEALTHCHECK --interval=30s --timeout=5s --start-period=30s --retries=3 CMD ["orchard", "healthcheck"]
ENTRYPOINT ["orchard"]
CMD ["serve"]
