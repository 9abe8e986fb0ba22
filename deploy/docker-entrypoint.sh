#!/bin/sh
# Entrypoint of the atoc image: runs `atoc ARGS...`, with two conveniences for compose services:
# - `actor` without --id gets a name unique to its container (ATOC_ACTOR_ID, or actor-<hostname>),
#   so `docker compose up --scale actor=8` needs no per-replica settings and a restarted
#   container comes back under the same name;
# - `learner` with ATOC_AUTO_RESUME=<run dir> adds --resume when that directory already holds a
#   checkpoint, so a restarted learner container continues its run instead of starting over.
set -eu

has_flag() {
  flag="$1"; shift
  for a in "$@"; do
    case "$a" in "$flag"|"$flag"=*) return 0 ;; esac
  done
  return 1
}

case "${1:-}" in
  actor)
    if ! has_flag --id "$@"; then
      # Docker sets HOSTNAME to the container's host name; actor ids allow [A-Za-z0-9_-]{1,64}.
      id="${ATOC_ACTOR_ID:-actor-${HOSTNAME:-$(cat /etc/hostname)}}"
      id="$(printf '%s' "$id" | tr -c 'A-Za-z0-9_-' '-' | cut -c1-64)"
      shift
      set -- actor --id "$id" "$@"
    fi
    ;;
  learner)
    if [ -n "${ATOC_AUTO_RESUME:-}" ] && ! has_flag --resume "$@" \
      && ls "$ATOC_AUTO_RESUME"/checkpoints/*/state.json >/dev/null 2>&1; then
      set -- "$@" --resume
    fi
    ;;
esac
exec atoc "$@"
