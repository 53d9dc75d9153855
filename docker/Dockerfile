# cagebindd image: build from the repository root with
#   docker build -f docker/Dockerfile -t cagebind .
#   docker run -p 8080:8080 -v cagebind-data:/data cagebind
FROM debian:12

WORKDIR /src
COPY scripts/deps.sh scripts/deps.sh
RUN bash scripts/deps.sh && rm -rf /var/lib/apt/lists/*
COPY . .
# A build/ copied from the host is not trusted: build from scratch.
RUN rm -rf build && make -j"$(nproc)" config=release build/release/cagebindd

# Compiled OpenCL programs are cached next to the data.
ENV CAGEBIND_CACHE_DIR=/data/cl-cache POCL_CACHE_DIR=/data/pocl-cache
VOLUME /data
EXPOSE 8080
HEALTHCHECK --interval=30s --timeout=3s CMD curl -fsS http://127.0.0.1:8080/livez || exit 1
ENTRYPOINT ["/src/build/release/cagebindd", "--listen", "0.0.0.0:8080", "--data-dir", "/data", \
            "--openapi", "/src/docs/openapi.yaml"]
