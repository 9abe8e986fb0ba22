#!/usr/bin/env bash
# Makes fresh random Zenoh credentials for the three atoc roles (learner, actor, monitor):
#   DIR/users.txt          `user:password` lines: the router's dictionary (router.json5)
#   DIR/<role>.password    one password per file: what `atoc --password-file` reads
# DIR defaults to deploy/secrets (git-ignored), where router.json5 and docker-compose.yml look.
# Existing files are kept unless --force is given.
#
# Permissions: DIR is 0700 (other users of this host cannot reach the files); the files are
# 0644 because docker compose bind-mounts them unchanged and the containers run as other uids.
set -euo pipefail

usage() { echo "usage: $0 [--force] [DIR]" >&2; exit 2; }

force=0
dir=""
for arg in "$@"; do
  case "$arg" in
    --force) force=1 ;;
    -h|--help) usage ;;
    -*) echo "unknown option $arg" >&2; usage ;;
    *) [ -z "$dir" ] || usage; dir="$arg" ;;
  esac
done
[ -n "$dir" ] || dir="$(cd "$(dirname "$0")" && pwd)/secrets"

roles=(learner actor monitor)
if [ "$force" -eq 0 ]; then
  for f in users.txt "${roles[@]/%/.password}"; do
    if [ -e "$dir/$f" ]; then
      echo "$dir/$f exists: keeping the credentials in $dir (use --force to replace them)" >&2
      exit 1
    fi
  done
fi

mkdir -p "$dir"
chmod 0700 "$dir"

# 128 random bits as 32 hex digits: no ':' (the dictionary's separator), no quoting trouble.
new_password() { od -An -tx1 -N16 /dev/urandom | tr -d ' \n'; }

umask 022
users="$dir/users.txt.tmp"
: > "$users"
for role in "${roles[@]}"; do
  pw="$(new_password)"
  [ "${#pw}" -eq 32 ] || { echo "could not read /dev/urandom" >&2; exit 1; }
  printf '%s\n' "$pw" > "$dir/$role.password"
  printf '%s:%s\n' "$role" "$pw" >> "$users"
done
mv "$users" "$dir/users.txt"
echo "wrote $dir/users.txt and ${roles[*]/%/.password} in $dir"
