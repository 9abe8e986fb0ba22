# TLS for the compose demo, on top of ../docker-compose.yml:
#   deploy/make-credentials.sh && deploy/zenoh/tls/make-certs.sh
#   docker compose -f docker-compose.yml -f deploy/docker-compose.tls.yml up --build
# The router listens on tls/0.0.0.0:7447 with the demo certificate; learner and actors check it
# against the demo CA and still log in with user/password. Paths are relative to the project
# directory (the repository root), as in the base file.
services:
  router:
    command: ["-c", "/atoc/deploy/zenoh/tls/router.json5"]
    secrets:
      - source: router_tls_cert
        target: /atoc/deploy/secrets/tls/router.crt
      - source: router_tls_key
        target: /atoc/deploy/secrets/tls/router.key

  learner:
    command:
      - learner
      - --config
      - deploy/compose-run.toml
      - --mode
      - client
      - --zenoh-config
      - deploy/zenoh/tls/client.json5
    secrets:
      - source: tls_ca
        target: /atoc/deploy/secrets/tls/ca.crt

  actor:
    command:
      - actor
      - --config
      - deploy/compose-run.toml
      - --mode
      - client
      - --zenoh-config
      - deploy/zenoh/tls/client.json5
    secrets:
      - source: tls_ca
        target: /atoc/deploy/secrets/tls/ca.crt

secrets:
  tls_ca:
    file: ${ATOC_SECRETS:-./deploy/secrets}/tls/ca.crt
  router_tls_cert:
    file: ${ATOC_SECRETS:-./deploy/secrets}/tls/router.crt
  router_tls_key:
    file: ${ATOC_SECRETS:-./deploy/secrets}/tls/router.key
