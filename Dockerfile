# bvhd in a container: built and unit-tested on Debian 12, run as user bvhd.
#   docker build -t bvhd .
#   docker run -p 8080:8080 -p 8081:8081 -v bvhd-clips:/var/lib/bvhd/clips bvhd
# Paths inside (those of `make install PREFIX=/usr/local`):
#   /etc/bvhd/bvhd.json        the config: mount your own over it (read-only is fine)
#   /var/lib/bvhd/clips        the clips, a volume: uploads survive a new container
#   /usr/local/share/bvhd/web  the viewer
# The daemon listens on 0.0.0.0 whatever the config's bind says (--bind), on the
# config's ports (8080 HTTP, 8081 WebSocket by default; the health check asks
# 127.0.0.1:8080/healthz, so a config that moves the HTTP port needs a new
# HEALTHCHECK). The admin token for uploads: -e BVHD_ADMIN_TOKEN=...
# User bvhd is uid/gid 999: a bind-mounted clips directory must be writable by it.

FROM debian:bookworm-slim AS build
RUN apt-get update && apt-get install -y --no-install-recommends \
        build-essential pkg-config libmicrohttpd-dev libjansson-dev libwebsockets-dev liblo-dev liburing-dev \
        libcmocka-dev \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY Makefile ./
COPY tools ./tools
COPY src ./src
COPY tests/unit ./tests/unit
COPY tests/api ./tests/api
COPY tests/data ./tests/data
COPY config ./config
COPY clips ./clips
COPY web ./web
# unit tests (cmocka, under ASan and UBSan) first: a failing test fails the build
RUN make unit-test
RUN make install PREFIX=/usr/local SYSCONFDIR=/etc LOCALSTATEDIR=/var DESTDIR=/out

FROM debian:bookworm-slim
RUN apt-get update && apt-get install -y --no-install-recommends \
        libmicrohttpd12 libjansson4 libwebsockets17 liblo7 liburing2 curl \
    && rm -rf /var/lib/apt/lists/*
RUN groupadd --system --gid 999 bvhd \
    && useradd --system --uid 999 --gid bvhd --home-dir /var/lib/bvhd --no-create-home \
        --shell /usr/sbin/nologin bvhd
COPY --from=build /out/ /
RUN chown -R bvhd:bvhd /var/lib/bvhd
VOLUME /var/lib/bvhd/clips
USER bvhd
WORKDIR /var/lib/bvhd
EXPOSE 8080 8081
HEALTHCHECK --interval=30s --timeout=5s --start-period=10s --retries=3 \
    CMD curl -fsS -o /dev/null http://127.0.0.1:8080/healthz || exit 1
STOPSIGNAL SIGTERM
CMD ["bvhd", "serve", "--config", "/etc/bvhd/bvhd.json", "--bind", "0.0.0.0"]
