#!/usr/bin/env bash
# Makes fresh random Zenoh credentials for atoc's roles:
#   DIR/users.txt          `user:password` lines: the router's dictionary (router.json5)
#   DIR/<user>.password    one password per file: what `atoc --password-file` reads
# DIR defaults to deploy/secrets (git-ignored), where router.json5 and docker-compose.yml look.
# Existing files are kept unless --force is given.
#
# Users: `learner`, `monitor`, and either
#   - one shared `actor` user (the default; the compose demo's replicas all log in with it, so any
#     of them may put under any actor's name: they trust one another), or
#   - with --actors N (users actor-0 ... actor-<N-1>) or --actors NAME,NAME,...: one user per
#     actor, named as the actor (`atoc actor --id NAME --user NAME`). Zenoh's ACL cannot tie a key
#     to the user who sent it, so this script also writes router configs with one rule set per
#     actor that lets it put only under its own name:
#       DIR/router.json5, DIR/router-tls.json5
#     (deploy/zenoh/router.json5 and tls/router.json5 with the rules added; `atoc router
#     --config DIR/router.json5`). There is no shared `actor` user then.
#
# Permissions: DIR is 0700 (other users of this host cannot reach the files); the files are
# 0644 because docker compose bind-mounts them unchanged and the containers run as other uids.
set -euo pipefail

usage() {
  echo "usage: $0 [--force] [--actors N|NAME,NAME,...] [DIR]" >&2
  exit 2
}

here="$(cd "$(dirname "$0")" && pwd)"
force=0
dir=""
actors_arg=""
while [ $# -gt 0 ]; do
  case "$1" in
    --force) force=1 ;;
    --actors)
      [ $# -ge 2 ] || { echo "--actors needs a count or a comma-separated list of names" >&2; usage; }
      actors_arg="$2"; shift ;;
    --actors=*) actors_arg="${1#--actors=}" ;;
    -h|--help) usage ;;
    -*) echo "unknown option $1" >&2; usage ;;
    *) [ -z "$dir" ] || usage; dir="$1" ;;
  esac
  shift
done
default_dir="$here/secrets"
[ -n "$dir" ] || dir="$default_dir"

# The per-actor users, validated as atoc validates actor ids.
actors=()
if [ -n "$actors_arg" ]; then
  if [[ "$actors_arg" =~ ^[0-9]+$ ]]; then
    if [ "$actors_arg" -lt 1 ] || [ "$actors_arg" -gt 1000 ]; then
      echo "--actors $actors_arg is out of range: give 1 to 1000 actors" >&2
      exit 2
    fi
    for ((i = 0; i < actors_arg; i++)); do actors+=("actor-$i"); done
  else
    IFS=',' read -r -a actors <<< "$actors_arg"
  fi
  declare -A seen=()
  for a in "${actors[@]}"; do
    if ! [[ "$a" =~ ^[A-Za-z0-9_-]{1,64}$ ]]; then
      echo "actor name '$a' is invalid: use [A-Za-z0-9_-], 1 to 64 characters" >&2
      exit 2
    fi
    case "$a" in
      learner|monitor|actor)
        echo "actor name '$a' is taken by a role: pick another" >&2
        exit 2 ;;
    esac
    if [ -n "${seen[$a]:-}" ]; then
      echo "actor name '$a' is given twice" >&2
      exit 2
    fi
    seen[$a]=1
  done
  roles=(learner monitor "${actors[@]}")
else
  roles=(learner actor monitor)
fi

outputs=(users.txt "${roles[@]/%/.password}")
[ "${#actors[@]}" -eq 0 ] || outputs+=(router.json5 router-tls.json5)
if [ "$force" -eq 0 ]; then
  for f in "${outputs[@]}"; do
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
[ "${#actors[@]}" -gt 0 ] || exit 0

# One rule set per actor, JSON5 lines for the three `@per-actor` markers of the router config.
per_actor_rules() {
  for a in "${actors[@]}"; do
    printf '      { id: "actor-%s-puts", permission: "allow", flows: ["ingress"], messages: ["put"],\n' "$a"
    printf '        key_exprs: ["atoc/*/exp/*/%s", "atoc/*/dq/*/%s", "atoc/*/status/actor/%s"] },\n' "$a" "$a" "$a"
    printf '      { id: "actor-%s-token", permission: "allow", flows: ["ingress"], messages: ["liveliness_token"],\n' "$a"
    printf '        key_exprs: ["atoc/*/alive/%s"] },\n' "$a"
  done
}
per_actor_subjects() {
  for a in "${actors[@]}"; do
    printf '      { id: "actor-%s", usernames: ["%s"] },\n' "$a" "$a"
  done
}
per_actor_policies() {
  for a in "${actors[@]}"; do
    printf '      { id: "actor-%s", subjects: ["actor-%s"],\n' "$a" "$a"
    printf '        rules: ["actor-%s-puts", "actor-%s-token", "actor-reads", "to-actor-data", "to-publishers-subscriptions"] },\n' "$a" "$a"
  done
}

# The template with the rules inserted after its markers. Outside the default DIR the config's
# `deploy/secrets/` paths (dictionary, TLS files) point at DIR instead.
write_router_config() {
  template="$1" out="$2"
  for marker in rules subjects policies; do
    grep -q "// @per-actor $marker" "$template" \
      || { echo "$template lacks the '// @per-actor $marker' marker" >&2; exit 1; }
  done
  rules="$(per_actor_rules)" subjects="$(per_actor_subjects)" policies="$(per_actor_policies)"
  secrets_path="deploy/secrets/"
  if [ "$(cd "$dir" && pwd)" != "$default_dir" ]; then secrets_path="$(cd "$dir" && pwd)/"; fi
  RULES="$rules" SUBJECTS="$subjects" POLICIES="$policies" SECRETS="$secrets_path" awk '
    { gsub(/"deploy\/secrets\//, "\"" ENVIRON["SECRETS"]); print }
    /\/\/ @per-actor rules/ { print ENVIRON["RULES"] }
    /\/\/ @per-actor subjects/ { print ENVIRON["SUBJECTS"] }
    /\/\/ @per-actor policies/ { print ENVIRON["POLICIES"] }
  ' "$template" > "$out.tmp"
  mv "$out.tmp" "$out"
}
write_router_config "$here/zenoh/router.json5" "$dir/router.json5"
write_router_config "$here/zenoh/tls/router.json5" "$dir/router-tls.json5"
echo "wrote $dir/router.json5 and $dir/router-tls.json5: ${#actors[@]} actors, each may put only under its own name"
