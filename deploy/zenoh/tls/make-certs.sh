#!/usr/bin/env bash
# Makes a self-signed demo CA and a router certificate signed by it, for the TLS configs in
# deploy/zenoh/tls/ (DEMO: a real deployment uses its own PKI):
#   DIR/ca.crt                 the CA clients trust (tls/client.json5: root_ca_certificate)
#   DIR/ca.key                 the CA key (keep it off the router; only needed to sign more)
#   DIR/router.crt, router.key the router's certificate and key (tls/router.json5)
# DIR defaults to deploy/secrets/tls (git-ignored). The router certificate names `router`
# (the compose service), `localhost` and 127.0.0.1; add the names clients use to reach the
# router as more arguments, e.g. DNS:zenoh.example.org IP:10.0.0.5.
# Existing files are kept unless --force is given. Needs openssl.
set -euo pipefail

usage() { echo "usage: $0 [--force] [--dir DIR] [DNS:name|IP:addr ...]" >&2; exit 2; }

force=0
dir=""
extra=()
while [ $# -gt 0 ]; do
  case "$1" in
    --force) force=1 ;;
    --dir) [ $# -ge 2 ] || usage; dir="$2"; shift ;;
    -h|--help) usage ;;
    DNS:*|IP:*) extra+=("$1") ;;
    *) echo "unknown argument $1 (names are given as DNS:name or IP:addr)" >&2; usage ;;
  esac
  shift
done
[ -n "$dir" ] || dir="$(cd "$(dirname "$0")/../.." && pwd)/secrets/tls"
command -v openssl >/dev/null || { echo "openssl is needed to make certificates" >&2; exit 1; }

if [ "$force" -eq 0 ]; then
  for f in ca.crt ca.key router.crt router.key; do
    if [ -e "$dir/$f" ]; then
      echo "$dir/$f exists: keeping the certificates in $dir (use --force to replace them)" >&2
      exit 1
    fi
  done
fi
mkdir -p "$dir"
chmod 0700 "$dir"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT

san="DNS:router,DNS:localhost,IP:127.0.0.1"
for n in ${extra[@]+"${extra[@]}"}; do san="$san,$n"; done

# ECDSA P-256 keys in PKCS#8: what rustls (zenoh's TLS) reads.
openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$tmp/ca.key" 2>/dev/null
openssl req -x509 -new -key "$tmp/ca.key" -sha256 -days 365 -subj "/CN=atoc demo CA" \
  -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign" \
  -out "$tmp/ca.crt"

openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$tmp/router.key" 2>/dev/null
openssl req -new -key "$tmp/router.key" -subj "/CN=router" -out "$tmp/router.csr"
cat > "$tmp/router.ext" <<EXT
basicConstraints=critical,CA:FALSE
keyUsage=critical,digitalSignature
extendedKeyUsage=serverAuth
subjectAltName=$san
EXT
openssl x509 -req -in "$tmp/router.csr" -CA "$tmp/ca.crt" -CAkey "$tmp/ca.key" -CAcreateserial \
  -days 365 -sha256 -extfile "$tmp/router.ext" -out "$tmp/router.crt" 2>/dev/null

# The router container runs as another uid and reads the key through a bind mount: 0644 inside a
# 0700 directory (see deploy/make-credentials.sh); the CA key stays 0600.
install -m 0644 "$tmp/ca.crt" "$tmp/router.crt" "$tmp/router.key" "$dir/"
install -m 0600 "$tmp/ca.key" "$dir/"
echo "wrote ca.crt, ca.key, router.crt, router.key in $dir (router names: $san)"
