# The image for a machine that can pull from a registry (Docker Hub): the
# release `swarm` built in the official Rust image, run in a slim Debian.
# The tests and deploy/build-image.sh do not use it (they build FROM scratch
# from this machine's own binary); its entry point is the same, so the
# compose files of `swarm compose` run on either.
#
#   docker build -f deploy/Dockerfile -t swarm:latest .
#
# (run from the repository's root; deploy/Dockerfile.dockerignore keeps
# target/ and runs/ out of the build context.)
FROM rust:1-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release --locked -p launch --bin swarm

FROM debian:bookworm-slim
COPY --from=build /src/target/release/swarm /swarm
ENTRYPOINT ["/swarm"]
