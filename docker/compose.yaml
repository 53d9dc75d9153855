# cagebindd with its data in a named volume and its API tokens as a secret
# (docs/deploy.md). From the repository root:
#   docker build -f docker/Dockerfile -t cagebind .
#   docker run --rm -u "$(id -u)" -v "$PWD/docker:/w" cagebind token add --tokens /w/cagebind-tokens alice --role admin
#   sudo chown 10001:10001 docker/cagebind-tokens   # readable by the image's user
#   docker compose -f docker/compose.yaml up -d
# The secret is mounted as /run/secrets/cagebind-tokens, where the entry
# point looks for it and passes --tokens; without it, the entry point refuses
# to serve 0.0.0.0 unauthenticated.
name: cagebind
services:
  cagebindd:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: cagebind
    restart: unless-stopped
    ports:
      # The host side stays on loopback: put a reverse proxy in front, or
      # change it to "8080:8080" once the token file (and TLS) is in place.
      - "127.0.0.1:8080:8080"
    volumes:
      - cagebind-data:/var/lib/cagebind
    secrets:
      - cagebind-tokens
    environment:
      CAGEBIND_LISTEN: "0.0.0.0:8080"
    # SIGTERM requeues running jobs; give them time to stop.
    stop_grace_period: 30s
    read_only: true
    tmpfs:
      - /tmp
    cap_drop:
      - ALL
    security_opt:
      - no-new-privileges:true
    # A GPU host with NVIDIA's Container Toolkit (docs/deploy.md):
    # deploy: {resources: {reservations: {devices: [{driver: nvidia, count: all, capabilities: [gpu]}]}}}

volumes:
  cagebind-data:

secrets:
  cagebind-tokens:
    file: ./cagebind-tokens
