# bvhd in a container: build on Debian 12, run the daemon on all interfaces.
#   docker build -t bvhd .
#   docker run -p 8080:8080 -p 8081:8081 bvhd
FROM debian:bookworm-slim AS build
RUN apt-get update && apt-get install -y --no-install-recommends \
        build-essential pkg-config libmicrohttpd-dev libjansson-dev libwebsockets-dev \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY Makefile ./
COPY tools ./tools
COPY src ./src
RUN make

FROM debian:bookworm-slim
RUN apt-get update && apt-get install -y --no-install-recommends \
        libmicrohttpd12 libjansson4 libwebsockets17 \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /srv/bvhd
COPY --from=build /src/build/bvhd /usr/local/bin/bvhd
COPY clips ./clips
COPY web ./web
COPY config ./config
EXPOSE 8080 8081
CMD ["bvhd", "serve", "--config", "config/bvhd.json", "--bind", "0.0.0.0"]
