#!/usr/bin/env bash
# Builds the compose demo's images from package registries only, for a machine that cannot pull
# images (no Docker Hub). With registry access `docker compose up --build` needs none of this.
#
#   atoc-base:bookworm   Debian bookworm (minbase) made by debootstrap, brought in by docker import
#   atoc:latest          the release `atoc` built on this host, on atoc-base (images/atoc.Dockerfile)
#   atoc-zenohd:1.10.2   the official router, `cargo install zenohd --version 1.10.2`, on atoc-base
#
# Then:  ATOC_ROUTER_IMAGE=atoc-zenohd:1.10.2 docker compose up --no-build
# (docker-compose v1: the same with `docker-compose`). Each image is built only when missing;
# --rebuild builds atoc:latest again (after a new release build).
#
# Usage: deploy/build-images.sh [--atoc BIN] [--zenohd BIN] [--work DIR] [--mirror URL] [--rebuild]
#   --atoc BIN     the atoc binary (default: $CARGO_TARGET_DIR or target, /release/atoc; built
#                  with `cargo build --release` when missing)
#   --zenohd BIN   a zenohd 1.10.2 binary (default: WORK/zenohd/bin/zenohd, installed when missing)
#   --work DIR     rootfs, zenohd and staging folders (default: $CARGO_TARGET_DIR or target, /images)
#   --mirror URL   Debian mirror for debootstrap (default http://deb.debian.org/debian)
# Needs root (debootstrap), docker, cargo, and debootstrap (apt-get install debootstrap).
set -euo pipefail
cd "$(dirname "$0")/.."

ZENOH_VERSION=1.10.2
target="${CARGO_TARGET_DIR:-target}"
atoc="$target/release/atoc"
zenohd=""
work="$target/images"
mirror="http://deb.debian.org/debian"
rebuild=0
while [ $# -gt 0 ]; do
  case "$1" in
    --atoc) atoc="$2"; shift ;;
    --zenohd) zenohd="$2"; shift ;;
    --work) work="$2"; shift ;;
    --mirror) mirror="$2"; shift ;;
    --rebuild) rebuild=1 ;;
    -h|--help) sed -n '2,22p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "build-images.sh: unknown option '$1' (see --help)" >&2; exit 2 ;;
  esac
  shift
done
mkdir -p "$work"
work="$(cd "$work" && pwd)"
zenohd="${zenohd:-$work/zenohd/bin/zenohd}"

have() { docker image inspect "$1" >/dev/null 2>&1; }
say() { echo "build-images: $*"; }

base() {
  if have atoc-base:bookworm; then say "atoc-base:bookworm is there"; return; fi
  command -v debootstrap >/dev/null || { echo "debootstrap is missing: apt-get install debootstrap" >&2; exit 1; }
  local root="$work/rootfs"
  rm -rf "$root"
  say "debootstrap bookworm into $root"
  debootstrap --variant=minbase bookworm "$root" "$mirror" >"$work/debootstrap.log" 2>&1 \
    || { tail -20 "$work/debootstrap.log" >&2; exit 1; }
  # What a container never reads: package caches and lists, documentation, translations.
  rm -rf "$root"/var/cache/apt/archives/*.deb "$root"/var/lib/apt/lists/* \
    "$root"/usr/share/doc/* "$root"/usr/share/man/* "$root"/usr/share/locale/*
  tar -C "$root" -c . | docker import -c 'CMD ["/bin/sh"]' - atoc-base:bookworm >/dev/null
  rm -rf "$root"
}

atoc_image() {
  if have atoc:latest && [ "$rebuild" = 0 ]; then say "atoc:latest is there (--rebuild to replace it)"; return; fi
  if [ ! -x "$atoc" ]; then
    say "no $atoc: cargo build --release"
    cargo build --release --locked -p atoc-cli --bin atoc
  fi
  local ctx="$work/ctx-atoc"
  rm -rf "$ctx" && mkdir -p "$ctx"
  cp "$atoc" "$ctx/atoc"
  cp deploy/docker-entrypoint.sh "$ctx/"
  cp -r deploy/zenoh "$ctx/zenoh"
  cp deploy/images/atoc.Dockerfile "$ctx/Dockerfile"
  docker build -q -t atoc:latest "$ctx" >/dev/null
  rm -rf "$ctx"
}

zenohd_image() {
  if have "atoc-zenohd:$ZENOH_VERSION"; then say "atoc-zenohd:$ZENOH_VERSION is there"; return; fi
  if [ ! -x "$zenohd" ]; then
    say "cargo install zenohd --version $ZENOH_VERSION (several minutes)"
    cargo install zenohd --version "$ZENOH_VERSION" --locked --root "$work/zenohd"
    zenohd="$work/zenohd/bin/zenohd"
  fi
  local ctx="$work/ctx-zenohd"
  rm -rf "$ctx" && mkdir -p "$ctx"
  cp "$zenohd" "$ctx/zenohd"
  cp deploy/images/zenohd.Dockerfile "$ctx/Dockerfile"
  docker build -q -t "atoc-zenohd:$ZENOH_VERSION" "$ctx" >/dev/null
  rm -rf "$ctx"
}

base
atoc_image
zenohd_image
docker image ls --format '{{.Repository}}:{{.Tag}}  {{.Size}}' | grep -E '^atoc(-base|-zenohd)?:' || true
