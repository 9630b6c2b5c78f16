# Multi-stage: build with the Rust toolchain, run from a small Debian image as a
# non-root user. The build command is README's (tests/deploy.rs checks they match).
FROM rust:1.95-slim-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release --locked --bin shapeshift
# The release profile keeps line tables for profiling; the image needs none (115 → ~20 MB).
RUN strip target/release/shapeshift

FROM debian:bookworm-slim
RUN useradd --system --uid 10001 --home-dir /data --shell /usr/sbin/nologin shapeshift \
    && mkdir -p /data && chown 10001:10001 /data
COPY --from=build /src/target/release/shapeshift /usr/local/bin/shapeshift
USER 10001:10001
ENV SHAPESHIFT_ADDR=0.0.0.0:8080 \
    SHAPESHIFT_DATA_DIR=/data
VOLUME ["/data"]
EXPOSE 8080
HEALTHCHECK --interval=10s --timeout=4s --start-period=10s --retries=3 \
    CMD ["shapeshift", "healthcheck", "--addr", "127.0.0.1:8080"]
ENTRYPOINT ["shapeshift"]
CMD ["serve", "--no-demo"]
