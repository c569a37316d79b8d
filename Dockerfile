# gestus: the server with the microphone (`mic` feature) and the browser demo,
# in a small runtime image. The default model is compiled into the binary
# (include_bytes! in crates/gestus-core/src/model/file.rs), so the image needs no model file.
# No Docker engine runs on the development machines: this file is kept
# correct by reading. See the README ("Docker") for build and run commands.

FROM rust:1-bookworm AS build
RUN apt-get update \
 && apt-get install -y --no-install-recommends libasound2-dev pkg-config \
 && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY . .
RUN cargo build --release --locked --features mic --bin gestus

FROM debian:bookworm-slim
# libasound2: cpal's ALSA backend; curl: the health check.
RUN apt-get update \
 && apt-get install -y --no-install-recommends libasound2 curl \
 && rm -rf /var/lib/apt/lists/* \
 && useradd --system --no-create-home --groups audio gestus
COPY --from=build /src/target/release/gestus /usr/local/bin/gestus
COPY --from=build /src/config/default.toml /etc/gestus/default.toml
COPY --from=build /src/examples/speech.wav /usr/share/gestus/speech.wav
USER gestus
EXPOSE 8040
HEALTHCHECK --interval=30s --timeout=3s --start-period=10s --retries=3 \
  CMD curl -fsS http://127.0.0.1:8040/healthz || exit 1
CMD ["gestus", "serve", "--listen", "0.0.0.0:8040"]
