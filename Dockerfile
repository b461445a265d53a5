# fingersynth server image on Debian 12: builds the binaries, builds the demo database, and serves it
# over gRPC on port 50051 with a health check (`fingersynth health`, exit 0 when SERVING).
#
#   docker build -t fingersynth --build-arg SOURCE_ID=$(git describe --always --dirty) .
#   docker run --rm -p 50051:50051 fingersynth                        # the demo database
#   docker run --rm -p 50051:50051 -v $PWD/out:/data fingersynth \
#       fingersynth-server --db /data/my.h5 --listen 0.0.0.0:50051       # your own database
#
# One stage (build tools stay in the image, ~1.5 GB): the runtime libraries are Debian's -dev
# packages' own, so nothing can drift between build and run. Tested only where a Docker engine runs
# (.ci/run builds and smoke-tests it when `docker info` answers; see docs/tools.md).
FROM debian:12

ENV DEBIAN_FRONTEND=noninteractive
WORKDIR /src
# The dependency list is the quick start's own (scripts/install_deps.sh), run before the sources
# are copied so that the layer is cached across source changes.
COPY scripts/install_deps.sh scripts/install_deps.sh
RUN apt-get update -qq && apt-get install -y -qq --no-install-recommends ca-certificates \
    && bash scripts/install_deps.sh && rm -rf /var/lib/apt/lists/*
COPY . .
ARG SOURCE_ID=unknown
ENV FINGERSYNTH_SOURCE_ID=${SOURCE_ID}
RUN rm -rf build && BUILD_TYPE=Release \
    BUILD_TARGETS="fingersynth fingersynth-server fingersynth-ingest fingersynth-democap" \
    bash scripts/build.sh -DFINGERSYNTH_VIEWER=OFF \
    && install -m 755 build/tools/fingersynth build/service/fingersynth-server \
       build/ingest/fingersynth-ingest build/democap/fingersynth-democap /usr/local/bin/ \
    && fingersynth-democap --out /srv/democap >/dev/null \
    && fingersynth-ingest build --manifest /srv/democap/manifest.json --out /srv/democap.h5 --quiet \
    && rm -rf build /root/.cache/ccache

EXPOSE 50051
HEALTHCHECK --interval=10s --timeout=5s --start-period=20s --retries=3 \
    CMD fingersynth health --server 127.0.0.1:50051 || exit 1
CMD ["fingersynth-server", "--db", "/srv/democap.h5", "--listen", "0.0.0.0:50051"]
