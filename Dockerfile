# gestus: build the binary, then copy it into a small runtime image.
# (No Docker engine runs on the development machines: this file is kept
# correct by reading. Build: docker build -t gestus .
# Run: docker run --rm -v "$PWD:/data" gestus prosody /data/speech.wav)
FROM rust:1-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release --locked --bin gestus

FROM debian:bookworm-slim
COPY --from=build /src/target/release/gestus /usr/local/bin/gestus
COPY --from=build /src/config /etc/gestus
COPY --from=build /src/examples/speech.wav /usr/share/gestus/speech.wav
ENTRYPOINT ["gestus"]
CMD ["prosody", "/usr/share/gestus/speech.wav"]
