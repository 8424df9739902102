#!/usr/bin/env bash
# docker/smoke.sh: build the image on this machine and run a two-container Ray cluster from it; not part
# of `make test` (minutes, needs root, buildah and podman). For machines with no Docker daemon and no
# container registry, only package mirrors (apt, PyPI):
#
#   apt-get install -y buildah podman debootstrap runc    # Debian 12
#   docker/smoke.sh 2>&1 | tee smoke.log
#
# Steps (each timed): the base image (docker/make-base.sh: debootstrap bookworm + python3, when missing),
# the image (buildah, chroot isolation, vfs storage, torch from a local wheel folder), a check that a
# root-owned run folder fails with the entrypoint's explanation, a Ray head and a Ray worker container on
# one podman network with token authentication (the head creates the token; the worker and the client get
# it with `ray get-auth-token` in the head), then `climb submit` of a tiny job from this checkout's venv
# through the head's dashboard port published on 127.0.0.1. Passes when: the job SUCCEEDED; its rollout
# worker ran in the worker container (workers.json names the worker's hostname, Ray lists 2 nodes); the
# run folder (checkpoint, TensorBoard events, an EGL-rendered video) is on the shared volume, a host folder,
# and readable by another host user. Then a lost worker container: a second worker container joins (both
# started with `--restart unless-stopped`, as docker/compose.yaml's workers are), a two-worker job starts,
# and once it has written a checkpoint the raylet of one worker container is killed from the host. Passes
# when the container restarted on its own, the run went on with the other worker ("did not come back ...
# goes on"), took the restarted one back ("is back") and the job SUCCEEDED with every step.
# Prints the timings and the image size.
#
# Settings (environment):
#   IMAGE=localhost/climb-rl:smoke  BASE_IMAGE=localhost/climb-base:bookworm-py311
#   TORCH_WHEELS=/opt/wheels        folder holding the torch wheel (empty: the image's TORCH_INDEX)
#   HOST_CA_BUNDLE=/etc/ssl/certs/ca-certificates.crt  mounted into the build's RUN steps so pip trusts
#                                   what this host trusts (e.g. a TLS-inspecting proxy); empty: not mounted
#   SMOKE_DIR=/var/tmp/climb-smoke  work folder: the run volume, a vfs storage.conf unless
#                                   CONTAINERS_STORAGE_CONF is set
#   SMOKE_PORT=18265  CLIMB=<repo>/.venv/bin/climb  PY=<repo>/.venv/bin/python  NOFILE / NPROC (container ulimits; default: what
#   this shell may set)  KEEP=1 (leave the containers running at the end)  SKIP_BUILD=1 (use IMAGE as
#   it is)  LAYERS=1 (buildah --layers: cache the steps)  SKIP_LOSS=1 (no lost-worker phase)
set -euo pipefail
cd "$(dirname "$0")/.."
REPO=$PWD
IMAGE=${IMAGE:-localhost/climb-rl:smoke}
BASE_IMAGE=${BASE_IMAGE:-localhost/climb-base:bookworm-py311}
TORCH_WHEELS=${TORCH_WHEELS-/opt/wheels}
HOST_CA_BUNDLE=${HOST_CA_BUNDLE-/etc/ssl/certs/ca-certificates.crt}
SMOKE_DIR=${SMOKE_DIR:-/var/tmp/climb-smoke}
SMOKE_PORT=${SMOKE_PORT:-18265}
CLIMB=${CLIMB:-$REPO/.venv/bin/climb}
PY=${PY:-$REPO/.venv/bin/python}
if [ ! -x "$PY" ] || [ ! -x "$CLIMB" ]; then
    echo "smoke: error: no $PY or $CLIMB: the host side (climb submit, Ray's state API) runs from this" \
         "checkout's venv; run \`make install\` first (or set PY= and CLIMB= to another environment)" >&2
    exit 1
fi
NET=climb-smoke
HEAD=climb-smoke-head
WORKER=climb-smoke-worker
WORKER2=climb-smoke-worker2
RUNS=$SMOKE_DIR/runs

mkdir -p "$SMOKE_DIR"
chmod 755 "$SMOKE_DIR"
if [ -z "${CONTAINERS_STORAGE_CONF:-}" ]; then
    # vfs: works where overlay mounts are not allowed; a storage root of its own, removable in one go
    cat > "$SMOKE_DIR/storage.conf" <<EOF
[storage]
driver = "vfs"
graphroot = "$SMOKE_DIR/storage"
runroot = "/run/climb-smoke"
EOF
    export CONTAINERS_STORAGE_CONF=$SMOKE_DIR/storage.conf
fi
# podman cannot raise limits here (no CAP_SYS_RESOURCE): pass ones this shell may set
NOFILE=${NOFILE:-$(ulimit -Hn)}
NPROC=${NPROC:-32768}
[ "$(ulimit -Hu)" = unlimited ] || [ "$NPROC" -le "$(ulimit -Hu)" ] || NPROC=$(ulimit -Hu)
RUN_OPTS=(--runtime runc --ulimit "nofile=$NOFILE:$NOFILE" --ulimit "nproc=$NPROC:$NPROC")

declare -a TIMES=()
phase_start=0
begin() { phase_start=$(date +%s.%N); echo; echo "=== $*"; }
end() {
    local s
    s=$(python3 -c "import sys; print(f'{float(sys.argv[2]) - float(sys.argv[1]):.1f}')" "$phase_start" "$(date +%s.%N)")
    TIMES+=("$1: $s s")
    echo "--- $1: $s s"
}
fail() { echo "SMOKE FAILED: $*" >&2; exit 1; }

cleanup() {
    if [ -z "${KEEP:-}" ]; then
        podman rm -f -t 5 "$HEAD" "$WORKER" "$WORKER2" >/dev/null 2>&1 || true
        podman network rm -f "$NET" >/dev/null 2>&1 || true
    fi
}
trap cleanup EXIT
cleanup

echo "smoke: $(date -u +%Y-%m-%dT%H:%M:%SZ) on $(hostname), $(nproc) cores, $(buildah --version), $(podman --version)"
echo "smoke: repo $(git -C "$REPO" rev-parse --short HEAD 2>/dev/null || echo '?') (+ working tree), image $IMAGE"

begin "base image $BASE_IMAGE"
docker/make-base.sh "$BASE_IMAGE"
end "base image"

begin "build $IMAGE (buildah bud, chroot isolation)"
# Without --layers buildah commits one layer per stage: with vfs every cached layer is a full copy of
# the file system (gigabytes each), so caching costs more disk and time than it saves here.
build_args=(--isolation chroot -f docker/Dockerfile --build-arg "BASE_IMAGE=$BASE_IMAGE" -t "$IMAGE")
[ -n "${LAYERS:-}" ] && build_args+=(--layers)
if [ -n "$TORCH_WHEELS" ]; then
    build_args+=(-v "$TORCH_WHEELS:/wheels:ro" --build-arg TORCH_FIND_LINKS=/wheels)
fi
if [ -n "$HOST_CA_BUNDLE" ]; then
    build_args+=(-v "$HOST_CA_BUNDLE:/etc/ssl/certs/ca-certificates.crt:ro")
fi
if [ -n "${SKIP_BUILD:-}" ]; then
    echo "smoke: SKIP_BUILD set: using the existing $IMAGE"
else
    buildah bud "${build_args[@]}" . 2>&1 | grep -E '^(\[|STEP|-->|image_check|Successfully)' \
        || fail "buildah bud failed"
    buildah rm --all >/dev/null 2>&1 || true  # the stages' working containers
fi
podman image exists "$IMAGE" || fail "no image $IMAGE after the build"
end "build"
size=$(podman image inspect --format '{{.Size}}' "$IMAGE")
echo "smoke: image $IMAGE: $(python3 -c "print(f'{int(\"$size\") / 1e9:.2f} GB')") ($size bytes," \
     "$(podman image inspect --format '{{len .RootFS.Layers}}' "$IMAGE") layers)"
podman run --rm "${RUN_OPTS[@]}" "$IMAGE" sh -c 'echo "smoke: in the image: $(id), $(climb --version), $(python -c "import ray, torch; print(\"ray\", ray.__version__, \"torch\", torch.__version__)")"'

begin "root-owned run folder: the entrypoint explains"
rm -rf "$SMOKE_DIR/root-owned" && mkdir -p "$SMOKE_DIR/root-owned" && chown 0:0 "$SMOKE_DIR/root-owned"
set +e
msg=$(podman run --rm "${RUN_OPTS[@]}" -v "$SMOKE_DIR/root-owned:/runs" "$IMAGE" climb train default 2>&1)
code=$?
set -e
echo "$msg" | fold -s -w 120
[ "$code" = 78 ] && grep -q "is not writable" <<<"$msg" && grep -q "chown 1000:1000 runs" <<<"$msg" \
    || fail "expected exit 78 and the chown advice, got exit $code"
end "root-owned check"

begin "cluster: head + worker on network $NET, token auth"
rm -rf "$RUNS" && mkdir -p "$RUNS" && chown 1000:1000 "$RUNS" && chmod 755 "$RUNS"
podman network create "$NET" >/dev/null
node_opts=("${RUN_OPTS[@]}" --network "$NET" --shm-size 512m -v "$RUNS:/runs")
podman run -d --name "$HEAD" --hostname climb-head --network-alias climb-head "${node_opts[@]}" -p "127.0.0.1:$SMOKE_PORT:8265" "$IMAGE" \
    ray start --head --block --port 6379 --num-cpus 0 --dashboard-host 0.0.0.0 \
    --object-store-memory 200000000 --disable-usage-stats >/dev/null
token=""
for _ in $(seq 60); do
    token=$(podman exec "$HEAD" ray get-auth-token 2>/dev/null) && [ -n "$token" ] && break
    sleep 1
done
[ -n "$token" ] || { podman logs "$HEAD" | tail -20; fail "the head made no token"; }
echo "smoke: got the head's token with \`podman exec $HEAD ray get-auth-token\` (${#token} characters)"
# as docker/compose.yaml's workers: a container whose raylet dies starts again and rejoins
worker_opts=("${node_opts[@]}" --restart unless-stopped -e RAY_AUTH_TOKEN="$token")
podman run -d --name "$WORKER" --hostname climb-worker "${worker_opts[@]}" "$IMAGE" \
    ray start --address climb-head:6379 --block --num-cpus 2 --object-store-memory 200000000 >/dev/null
export RAY_AUTH_TOKEN=$token
# alive nodes as "ip(head):Ncpu ...", from Ray's state API through the head's dashboard port
nodes_alive() {
    "$PY" - "http://127.0.0.1:$SMOKE_PORT" <<'EOF' 2>"$SMOKE_DIR/nodes.err" || true
import sys
from ray.util.state import list_nodes
alive = [n for n in list_nodes(address=sys.argv[1]) if n.state == "ALIVE"]
print(" ".join(f"{n.node_ip}{'(head)' if n.is_head_node else ''}:{n.resources_total.get('CPU', 0):g}cpu" for n in alive))
EOF
}
nodes=""
for _ in $(seq 120); do
    nodes=$(nodes_alive)
    [ "$(wc -w <<<"$nodes")" = 2 ] && break
    sleep 1
done
[ "$(wc -w <<<"$nodes")" = 2 ] || { podman logs "$WORKER" | tail -20; tail -5 "$SMOKE_DIR/nodes.err";
                                    fail "the worker did not join: nodes '$nodes' (the state API's last error above)"; }
head_ip=$(podman inspect --format "{{(index .NetworkSettings.Networks \"$NET\").IPAddress}}" "$HEAD")
worker_ip=$(podman inspect --format "{{(index .NetworkSettings.Networks \"$NET\").IPAddress}}" "$WORKER")
echo "smoke: Ray nodes: $nodes (head container $head_ip, worker container $worker_ip)"
end "cluster up"

begin "climb submit (host venv) -> http://127.0.0.1:$SMOKE_PORT"
set +e
"$CLIMB" submit default --address "http://127.0.0.1:$SMOKE_PORT" --logdir /runs \
    --set logging.run_name=smoke --set workers.num_workers=1 --set workers.envs_per_worker=2 \
    --set train.total_steps=512 --set train.steps_per_iteration=256 --set env.max_episode_steps=128 \
    --set 'algo.policy_net.hidden_sizes=[16]' --set 'algo.value_net.hidden_sizes=[16]' \
    --set algo.n_epochs=1 --set algo.minibatch_size=128 --set checkpoint.every=1 --set logging.eval_every=0 \
    --set logging.video_every=2 --set logging.video_steps=50 > "$SMOKE_DIR/submit.log" 2>&1
code=$?
set -e
grep -E '^climb: ' "$SMOKE_DIR/submit.log" || true
tail -5 "$SMOKE_DIR/submit.log"
end "submit + train"

begin "checks"
ok=1
check() { if eval "$2"; then echo "PASS  $1"; else echo "FAIL  $1"; ok=0; fi; }
check "the job server refuses a client with a wrong token" \
      "! RAY_AUTH_TOKEN=wrong-token '$PY' -c \"from ray.job_submission import JobSubmissionClient as C; C('http://127.0.0.1:$SMOKE_PORT').list_jobs()\" >/dev/null 2>&1"
check "climb submit exited 0 and the job SUCCEEDED" \
      "[ $code = 0 ] && grep -q 'finished: SUCCEEDED' '$SMOKE_DIR/submit.log'"
check "submit saw a remote head behind 127.0.0.1 and ran the image's climb" \
      "grep -q 'runs on another machine or in a container' '$SMOKE_DIR/submit.log'"
run=$RUNS/smoke
check "the run folder is on the host side of the shared volume: $run" "[ -f '$run/workers.json' ]"
if [ -f "$run/workers.json" ]; then
    echo "      workers.json: $(tr -d ' \n' < "$run/workers.json")"
    check "its rollout worker ran in the worker container (hostname climb-worker)" \
          "python3 -c \"import json,sys; w=json.load(open('$run/workers.json'))['workers']; sys.exit(not w or any(x['hostname'] != 'climb-worker' for x in w))\""
fi
check "a checkpoint, TensorBoard events and an EGL-rendered video were written" \
      "ls '$run'/checkpoints/*.pt >/dev/null 2>&1 && ls '$run'/events.out.tfevents.* >/dev/null 2>&1 && ls '$run'/videos/*.mp4 >/dev/null 2>&1"
# the host user who owns the run folder (uid 1000 here, see the chown above) reads every file in it
check "every file of the run folder is readable on the host by its owner, host uid 1000 (not root)" \
      "setpriv --reuid=1000 --regid=1000 --clear-groups sh -c 'find \"$run\" -type f -exec cat {} + > /dev/null'"
echo "      owner on the host: $(stat -c '%u:%g %A' "$run") $(find "$run" -type f | wc -l) files, $(du -sh "$run" | cut -f1)"
private=$(find "$run" -type f ! -perm -o=r | sed "s|$run/||" | tr '\n' ' ')
[ -z "$private" ] || echo "NOTE  not readable by other host users (mode 600): $private"
ls -R "$run" | head -20
end "checks"

if [ -z "${SKIP_LOSS:-}" ]; then
    begin "a lost worker container: the run goes on and takes it back"
    podman run -d --name "$WORKER2" --hostname climb-worker2 "${worker_opts[@]}" "$IMAGE" \
        ray start --address climb-head:6379 --block --num-cpus 1 --object-store-memory 200000000 >/dev/null
    for _ in $(seq 120); do [ "$(nodes_alive | wc -w)" = 3 ] && break; sleep 1; done
    echo "smoke: Ray nodes: $(nodes_alive)"
    loss=$RUNS/loss
    # three workers of one CPU fill the three worker CPUs, so one runs in worker2 and nothing else has room
    # for it while worker2 is gone (the learner needs no CPU; the head has none)
    "$CLIMB" submit default --address "http://127.0.0.1:$SMOKE_PORT" --logdir /runs \
        --set logging.run_name=loss --set workers.num_workers=3 --set workers.envs_per_worker=2 \
        --set workers.recovery_timeout_s=10 --set train.total_steps=153600 --set train.steps_per_iteration=1536 \
        --set env.max_episode_steps=128 --set 'algo.policy_net.hidden_sizes=[16]' \
        --set 'algo.value_net.hidden_sizes=[16]' --set algo.n_epochs=1 --set algo.minibatch_size=512 --set checkpoint.every=2 \
        --set logging.eval_every=0 > "$SMOKE_DIR/loss.log" 2>&1 &
    submit_pid=$!
    for _ in $(seq 300); do ls "$loss"/checkpoints/*.pt >/dev/null 2>&1 && break; sleep 1; done
    ls "$loss"/checkpoints/*.pt >/dev/null 2>&1 || { kill "$submit_pid"; tail -20 "$SMOKE_DIR/loss.log"; fail "no checkpoint"; }
    killed_at=$(date +%s)
    # from the host: the raylet whose PID namespace is the container's (the image has no pkill)
    ns=$(readlink "/proc/$(podman inspect --format '{{.State.Pid}}' "$WORKER2")/ns/pid")
    killed=""
    for pid in $(pgrep -f 'raylet/raylet '); do
        [ "$(readlink "/proc/$pid/ns/pid")" = "$ns" ] && kill -9 "$pid" && killed="$killed $pid"
    done
    [ -n "$killed" ] || fail "found no raylet of $WORKER2 to kill"
    echo "smoke: killed the raylet of $WORKER2 (host pid$killed) once $(ls "$loss"/checkpoints/*.pt | head -1) existed"
    set +e
    wait "$submit_pid"
    code=$?
    set -e
    grep -E 'did not come back|is back|finished:|total_steps' "$SMOKE_DIR/loss.log" | cut -c1-200 || true
    steps=$(grep -Eo 'total_steps += [0-9]+' "$SMOKE_DIR/loss.log" | grep -Eo '[0-9]+$' | tail -1)
    restarts=$(podman inspect --format '{{.RestartCount}}' "$WORKER2")
    check "the killed worker container restarted on its own (--restart unless-stopped): $restarts restart(s)" \
          "[ '$restarts' -ge 1 ] && [ \"\$(podman inspect --format '{{.State.Running}}' '$WORKER2')\" = true ]"
    check "the run went on without the lost worker" "grep -q 'did not come back' '$SMOKE_DIR/loss.log'"
    check "and took it back when its container rejoined" "grep -q 'is back' '$SMOKE_DIR/loss.log'"
    check "the job SUCCEEDED with every step ($(( $(date +%s) - killed_at )) s after the kill)" \
          "[ $code = 0 ] && grep -q 'finished: SUCCEEDED' '$SMOKE_DIR/loss.log' && [ '${steps:-0}' -ge 153600 ]"
    end "lost worker"
fi

echo
echo "=== timings"
printf '  %s\n' "${TIMES[@]}"
echo "  image size: $size bytes"
[ "$ok" = 1 ] || fail "see the FAIL lines above (job log: $SMOKE_DIR/submit.log)"
echo "SMOKE PASSED"
