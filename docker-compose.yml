# atoc across containers: a Zenoh router (the official image, pinned to the zenoh version atoc
# builds against), one learner and N actors as Zenoh clients of it, with user/password
# authentication and the access-control list of deploy/zenoh/router.json5.
#
#   deploy/make-credentials.sh                 # once: random passwords in deploy/secrets/
#   docker compose up --build                  # router + learner + 2 actors
# Without access to an image registry, build every image from package registries first:
#   deploy/build-images.sh && ATOC_ROUTER_IMAGE=atoc-zenohd:1.10.2 docker compose up --no-build
#   docker compose up --scale actor=8 -d       # 8 actors
#   docker compose logs -f learner
#   docker compose down                        # the run directory stays in the `runs` volume
#
# TLS instead of TCP: docker compose -f docker-compose.yml -f deploy/docker-compose.tls.yml up
# More machines: the router port 7447 is published on 127.0.0.1 only; ATOC_ROUTER_BIND=0.0.0.0
# docker compose up publishes it on every interface, then run
# `atoc actor --mode client --connect tcp/HOST:7447` there (deploy/README.md). Multicast scouting is off everywhere; every endpoint is explicit.

x-atoc: &atoc
  image: atoc:latest
  build:
    context: .
    dockerfile: deploy/Dockerfile
  init: true
  depends_on:
    - router
  volumes:
    - ./deploy/zenoh:/atoc/deploy/zenoh:ro
    - ./deploy/compose-run.toml:/atoc/deploy/compose-run.toml:ro
  # atoc stops on SIGINT/SIGTERM; the learner writes a checkpoint first.
  stop_signal: SIGINT
  stop_grace_period: 60s

services:
  router:
    # ATOC_ROUTER_IMAGE=atoc-zenohd:1.10.2: the same router built by deploy/build-images.sh.
    image: ${ATOC_ROUTER_IMAGE:-eclipse/zenoh:1.10.2}
    init: true
    restart: unless-stopped
    # router.json5 names its files relative to the working directory (deploy/secrets/users.txt).
    working_dir: /atoc
    command: ["-c", "/atoc/deploy/zenoh/router.json5"]
    environment:
      RUST_LOG: info
    volumes:
      - ./deploy/zenoh:/atoc/deploy/zenoh:ro
    secrets:
      - source: zenoh_users
        target: /atoc/deploy/secrets/users.txt
    # Published on this host's loopback only: other machines cannot reach the router unless you
    # say so, e.g. ATOC_ROUTER_BIND=0.0.0.0 (every interface) or the address of one interface.
    # ATOC_ROUTER_PORT moves the host's side (the container always listens on 7447).
    ports:
      - "${ATOC_ROUTER_BIND:-127.0.0.1}:${ATOC_ROUTER_PORT:-7447}:7447"

  learner:
    <<: *atoc
    restart: unless-stopped
    command:
      - learner
      - --config
      - deploy/compose-run.toml
      - --mode
      - client
      - --zenoh-config
      - deploy/zenoh/client.json5
    environment:
      RUST_LOG: info,zenoh=warn
      ATOC_ZENOH_USER: learner
      ATOC_ZENOH_PASSWORD_FILE: /run/secrets/learner_password
      # A restarted learner container resumes from its newest checkpoint (deploy/docker-entrypoint.sh).
      ATOC_AUTO_RESUME: runs/compose
    secrets:
      - learner_password
    volumes:
      - ./deploy/zenoh:/atoc/deploy/zenoh:ro
      - ./deploy/compose-run.toml:/atoc/deploy/compose-run.toml:ro
      - runs:/atoc/runs

  actor:
    <<: *atoc
    restart: unless-stopped
    # Each replica names itself actor-<container hostname> (deploy/docker-entrypoint.sh).
    command:
      - actor
      - --config
      - deploy/compose-run.toml
      - --mode
      - client
      - --zenoh-config
      - deploy/zenoh/client.json5
    environment:
      RUST_LOG: info,zenoh=warn
      ATOC_ZENOH_USER: actor
      ATOC_ZENOH_PASSWORD_FILE: /run/secrets/actor_password
    secrets:
      - actor_password
    deploy:
      replicas: 2

volumes:
  runs:

# Files on the host, mounted read-only under /run/secrets (or the given target); made by
# deploy/make-credentials.sh. ATOC_SECRETS=./deploy/demo-credentials uses the public demo ones.
secrets:
  zenoh_users:
    file: ${ATOC_SECRETS:-./deploy/secrets}/users.txt
  learner_password:
    file: ${ATOC_SECRETS:-./deploy/secrets}/learner.password
  actor_password:
    file: ${ATOC_SECRETS:-./deploy/secrets}/actor.password
