# cagebindd image, built from the repository root:
#   docker build -f docker/Dockerfile -t cagebind .
#   docker compose -f docker/compose.yaml up      (volume, token secret)
# Two stages: the build stage installs scripts/deps.sh's build tier and runs
# `make install`; the runtime stage installs only its runtime tier
# (scripts/deps.sh --runtime) and the installed files. The daemon runs as
# the user cagebind, its data in the volume /var/lib/cagebind, and starts
# through docker/entrypoint.sh, which adds --tokens when a token file is
# mounted (docs/deploy.md). BASE picks the Debian 12 image both stages
# start from (scripts/docker-test.sh builds on a debootstrapped one).
ARG BASE=debian:bookworm-slim

FROM ${BASE} AS build
SHELL ["/bin/bash", "-o", "pipefail", "-c"]
WORKDIR /src
COPY scripts/deps.sh scripts/deps.sh
RUN bash scripts/deps.sh && rm -rf /var/lib/apt/lists/*
# Only what `make install` reads, so that a change to the tests or scripts
# keeps the compiled layer cached.
COPY Makefile ./
COPY lib lib
COPY kernels kernels
COPY server server
COPY client client
COPY docs/man docs/man
COPY docs/openapi.yaml docs/
RUN make -j"$(nproc)" config=release install DESTDIR=/out PREFIX=/usr/local

FROM ${BASE} AS runtime
SHELL ["/bin/bash", "-o", "pipefail", "-c"]
COPY scripts/deps.sh /tmp/deps.sh
RUN bash /tmp/deps.sh --runtime && rm -rf /var/lib/apt/lists/* /tmp/deps.sh
# NVIDIA's Container Toolkit (docker run --gpus, CDI) mounts the driver's
# OpenCL library but no .icd file naming it; where the library is absent the
# loader skips this entry and PoCL serves (docs/deploy.md).
RUN install -d /etc/OpenCL/vendors && echo libnvidia-opencl.so.1 >/etc/OpenCL/vendors/nvidia.icd
# A fixed uid, so that a volume or a bind mount can be chowned to it on the
# host; -l: no lastlog entry (a sparse file as large as the uid).
RUN useradd --system -l --uid 10001 --user-group --home-dir /var/lib/cagebind \
        --shell /usr/sbin/nologin cagebind && \
    install -d -o cagebind -g cagebind -m 0750 /var/lib/cagebind
# The binaries are statically linked against the engine; the OpenAPI document
# is where cagebindd looks for it (PREFIX/share/cagebind).
COPY --from=build /out/usr/local/bin/cagebindd /out/usr/local/bin/cagebind /usr/local/bin/
COPY --from=build /out/usr/local/share/cagebind/ /usr/local/share/cagebind/
COPY docker/entrypoint.sh /usr/local/lib/cagebind/entrypoint
COPY docker/healthcheck.sh /usr/local/lib/cagebind/healthcheck

# Compiled OpenCL programs (ours and PoCL's) are cached in the volume too.
ENV HOME=/var/lib/cagebind CAGEBIND_CACHE_DIR=/var/lib/cagebind/cache
VOLUME /var/lib/cagebind
WORKDIR /var/lib/cagebind
# Numeric, so that a runtime checking "not root" (Kubernetes' runAsNonRoot)
# need not read the image's /etc/passwd.
USER 10001:10001
EXPOSE 8080
# /readyz, not /livez: ready means the workers have warmed up on the engine.
HEALTHCHECK --interval=30s --timeout=5s --start-period=20s --retries=3 \
    CMD ["/usr/local/lib/cagebind/healthcheck"]
ENTRYPOINT ["/usr/local/lib/cagebind/entrypoint"]
