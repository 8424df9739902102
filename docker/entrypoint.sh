#!/bin/bash
# climb-entrypoint: the image's entrypoint (under tini) for `docker run`, `podman run` and compose. It
# checks two things that otherwise fail deep inside Ray or training, then runs the command unchanged:
#
# 1. The run folder (CLIMB_RUNS_DIR, default /runs) must be writable by the container's user before
#    `climb train|eval` or `ray start --head` (whose jobs write there). A host folder that Docker
#    creates for `-v "$PWD/runs:/runs"` belongs to root, and the image runs as uid 1000.
# 2. Ray token authentication (on by default since Ray 2.52; RAY_AUTH_MODE=disabled turns it off, which
#    must then be set on every node and client). For `ray start`:
#      * RAY_AUTH_TOKEN set (non-empty): used as it is, on the head and on the workers.
#      * otherwise the token file (RAY_AUTH_TOKEN_PATH, default ~/.ray/auth_token = /home/ray/.ray/auth_token):
#        the head creates it when missing (256 random bits); a worker waits up to CLIMB_TOKEN_WAIT seconds
#        (default 60) for it, which is how docker/compose.yaml shares one token through a volume.
#    A client (`climb submit`, `ray job ...`) needs the same token: `ray get-auth-token` inside the head
#    container prints it; export it as RAY_AUTH_TOKEN on the client.
#
# KubeRay replaces the container's command with its own `ray start`, so this script does not run there:
# KubeRay's authOptions and the pod's fsGroup do the same (docker/kuberay-*.yaml).
set -euo pipefail

say() { printf 'climb-entrypoint: %s\n' "$*" >&2; }
die() { printf 'climb-entrypoint: error: %s\n' "$*" >&2; exit 78; }

runs=${CLIMB_RUNS_DIR:-/runs}

check_runs_writable() {
    [ -n "${CLIMB_SKIP_RUNS_CHECK:-}" ] && return 0
    [ -d "$runs" ] || mkdir -p "$runs" 2>/dev/null || die "cannot create the run folder $runs"
    local probe="$runs/.climb-write-test.$$"
    if ( : > "$probe" ) 2>/dev/null; then
        rm -f "$probe"
        return 0
    fi
    local owner mode
    owner=$(stat -c '%u:%g' "$runs")
    mode=$(stat -c '%A' "$runs")
    die "the run folder $runs is not writable by this container's user (uid $(id -u), gid $(id -g));" \
        "it belongs to uid:gid $owner with mode $mode. A host folder that Docker created for a bind" \
        "mount (-v \"\$PWD/runs:$runs\") belongs to root. Fix it in one of these ways:" \
        "(1) on the host, before starting: mkdir -p runs && sudo chown $(id -u):$(id -g) runs;" \
        "(2) run as your own user: docker run --user \"\$(id -u):\$(id -g)\" ... (the folder must be yours);" \
        "(3) use a named volume instead of a host folder: -v climb-runs:$runs;" \
        "(4) on Kubernetes: securityContext.fsGroup: $(id -g) on the pod."
}

is_head=0
is_ray_start=0
if [ "${1:-}" = ray ] && [ "${2:-}" = start ]; then
    is_ray_start=1
    for arg in "$@"; do [ "$arg" = --head ] && is_head=1; done
fi

case "${1:-} ${2:-}" in
    "climb train"|"climb eval") check_runs_writable ;;
esac
[ "$is_head" = 1 ] && check_runs_writable

# An arbitrary --user without a home of its own: give Ray and pip a writable HOME.
if [ ! -w "${HOME:-/nonexistent}" ]; then
    export HOME=/tmp/home-$(id -u)
    mkdir -p "$HOME"
fi

# Fail closed: a token that is a placeholder, or a variable a tool did not expand (Debian's podman-compose
# 1.0.3 passes "${RAY_AUTH_TOKEN:-}" through literally), is one anyone can guess. The token is never printed.
check_token() {  # $1: the token, $2: where it came from
    case "$1" in
        *'$'*|*'{'*|*'}'*|*'<'*|*'>'*|*' '*|changeme|CHANGEME|token|TOKEN|secret|SECRET|placeholder|xxx*|XXX*)
            die "Ray token authentication: the token in $2 is a placeholder or an unexpanded variable, not a" \
                "secret; set RAY_AUTH_TOKEN to one, e.g. \$(python3 -c 'import secrets; print(secrets.token_hex(32))')," \
                "and use podman-compose >= 1.1 or docker compose (both expand \${VAR:-})";;
    esac
    [ "${#1}" -ge 16 ] || die "Ray token authentication: the token in $2 has ${#1} characters; use at least" \
        "16, e.g. \$(python3 -c 'import secrets; print(secrets.token_hex(32))')"
}

if [ "$is_ray_start" = 1 ] && [ "${RAY_AUTH_MODE:-token}" != disabled ]; then
    # compose passes "${RAY_AUTH_TOKEN:-}" as an empty value when the variable is not set
    [ -n "${RAY_AUTH_TOKEN:-}" ] || unset RAY_AUTH_TOKEN
    [ -n "${RAY_AUTH_TOKEN_PATH:-}" ] || unset RAY_AUTH_TOKEN_PATH
    token_file=${RAY_AUTH_TOKEN_PATH:-$HOME/.ray/auth_token}
    if [ -n "${RAY_AUTH_TOKEN:-}" ]; then
        check_token "$RAY_AUTH_TOKEN" RAY_AUTH_TOKEN
        say "Ray token authentication: using RAY_AUTH_TOKEN from the environment"
    elif [ "$is_head" = 1 ]; then
        if [ ! -s "$token_file" ]; then
            mkdir -p "$(dirname "$token_file")"
            (umask 077 && python3 -c "import secrets; print(secrets.token_hex(32), end='')" > "$token_file")
            say "Ray token authentication: created a new token in $token_file"
        else
            check_token "$(cat "$token_file")" "$token_file"
            say "Ray token authentication: using the token in $token_file"
        fi
        say "clients need it: run \`ray get-auth-token\` in this container (docker/podman exec <container>" \
            "ray get-auth-token) and export it as RAY_AUTH_TOKEN where you run climb submit / ray job"
    else
        wait_s=${CLIMB_TOKEN_WAIT:-60}
        for _ in $(seq "$wait_s"); do [ -s "$token_file" ] && break; sleep 1; done
        [ -s "$token_file" ] || die "Ray token authentication is on but this worker has no token: set" \
            "RAY_AUTH_TOKEN to the head's token (\`ray get-auth-token\` in the head container prints it)," \
            "mount the head's token file at $token_file, or start every node and client with" \
            "RAY_AUTH_MODE=disabled."
        check_token "$(cat "$token_file")" "$token_file"
        say "Ray token authentication: using the token in $token_file"
    fi
fi

exec "$@"
