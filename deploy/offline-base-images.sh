#!/usr/bin/env bash
# Builds local stand-ins for the Dockerfile's two base images where Docker Hub cannot be
# reached (as on our build machines): debian:bookworm-slim from debootstrap, and
# rust:1.95-slim-bookworm as that plus gcc and this machine's Rust toolchain. Then
# `docker build .` works unchanged. Needs root, debootstrap, docker and Rust 1.95.
set -euo pipefail
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

debootstrap --variant=minbase bookworm "$work/rootfs" http://deb.debian.org/debian >/dev/null
tar -C "$work/rootfs" -c . | docker import - debian:bookworm-slim

mkdir "$work/rust"
rustc --version | grep -q '^rustc 1\.95\.' || { echo "needs Rust 1.95 as rustc" >&2; exit 1; }
cp -rL "$(rustc --print sysroot)" "$work/rust/toolchain"
rm -rf "$work/rust/toolchain/share/doc"
# A TLS-intercepting proxy's root certificate, if the machine has one, reaches crates.io.
cp /etc/ssl/certs/ca-certificates.crt "$work/rust/"
cat >"$work/rust/Dockerfile" <<'EOF'
FROM debian:bookworm-slim
RUN apt-get update && apt-get install -y --no-install-recommends gcc libc6-dev binutils \
    ca-certificates && rm -rf /var/lib/apt/lists/*
COPY toolchain /usr/local/rust
COPY ca-certificates.crt /etc/ssl/certs/ca-certificates.crt
ENV PATH=/usr/local/rust/bin:$PATH CARGO_HOME=/usr/local/cargo
EOF
docker build -q -t rust:1.95-slim-bookworm "$work/rust"
