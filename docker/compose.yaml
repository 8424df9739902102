# A local multi-container Ray cluster for climb-rl: a Ray head, N Ray workers and TensorBoard, all from
# the image of docker/Dockerfile, with Ray token authentication. Works with `docker compose` and
# `podman compose` / podman-compose (run from the repository root; paths below are relative to docker/):
#
#   docker compose -f docker/compose.yaml build                  # or: docker/smoke.sh builds it with buildah
#   docker compose -f docker/compose.yaml up -d --scale ray-worker=2
#   export RAY_AUTH_TOKEN=$(docker compose -f docker/compose.yaml exec -T ray-head ray get-auth-token)
#   climb submit default --address http://127.0.0.1:8265 --logdir /runs
#   open http://127.0.0.1:6006 (TensorBoard on /runs); docker compose -f docker/compose.yaml down
#
# Token: the head creates one in the ray-auth volume (/home/ray/.ray/auth_token) on its first start and
# the workers read it from there; or set RAY_AUTH_TOKEN (in the shell or in docker/.env) and every
# container uses that one. Clients (climb submit, ray job ...) need it as RAY_AUTH_TOKEN.
#
# Run folders: the volume `runs` (a named volume by default; CLIMB_RUNS=/abs/host/folder for a host
# folder, which must be writable by uid 1000: mkdir -p runs && sudo chown 1000:1000 runs). Read them on
# the host with TensorBoard, `docker compose cp ray-head:/runs/<run> .`, or the volume's mountpoint.
#
# Settings (environment or docker/.env): CLIMB_IMAGE (default climb-rl:0.2.0), CLIMB_BASE_IMAGE and
# CLIMB_TORCH_INDEX (build), CLIMB_WORKER_CPUS (Ray CPUs per worker, default 2), CLIMB_DASHBOARD_PORT
# (8265), CLIMB_TENSORBOARD_PORT (6006), CLIMB_NOFILE / CLIMB_NPROC (container ulimits; lower them where
# the engine may not raise limits, e.g. CLIMB_NOFILE=20000 CLIMB_NPROC=32768 under podman here).
name: climb

x-ray-node: &ray-node
  image: ${CLIMB_IMAGE:-climb-rl:0.2.0}
  environment:
    RAY_AUTH_TOKEN: ${RAY_AUTH_TOKEN:-}      # empty: the entrypoint uses the token file of ray-auth
    RAY_AUTH_MODE: ${RAY_AUTH_MODE:-token}
  shm_size: 1gb                              # Ray's object store lives in /dev/shm
  ulimits: &ulimits
    nofile: {soft: "${CLIMB_NOFILE:-65536}", hard: "${CLIMB_NOFILE:-65536}"}
    nproc: {soft: "${CLIMB_NPROC:-65536}", hard: "${CLIMB_NPROC:-65536}"}
  volumes:
    - ${CLIMB_RUNS:-runs}:/runs
    - ray-auth:/home/ray/.ray

services:
  ray-head:
    <<: *ray-node
    build:
      context: ..
      dockerfile: docker/Dockerfile
      args:
        BASE_IMAGE: ${CLIMB_BASE_IMAGE:-python:3.11-slim-bookworm}
        TORCH_INDEX: ${CLIMB_TORCH_INDEX:-https://download.pytorch.org/whl/cpu}
    hostname: ray-head
    # num-cpus 0: the head runs the job drivers, the dashboard and the job server; actors go to workers
    command: [ray, start, --head, --block, --port=6379, --num-cpus=0, --dashboard-host=0.0.0.0,
              --disable-usage-stats]
    ports:
      - "127.0.0.1:${CLIMB_DASHBOARD_PORT:-8265}:8265"     # job server + dashboard, this machine only

  ray-worker:
    <<: *ray-node
    command: [ray, start, --address=ray-head:6379, --block, "--num-cpus=${CLIMB_WORKER_CPUS:-2}"]
    depends_on: [ray-head]
    # a worker container that exits (a crash, OOM, its raylet killed) starts again and rejoins the cluster;
    # a run that lost its workers went on with the others and takes them back on the new node
    restart: unless-stopped
    deploy:
      replicas: 1                            # more: up --scale ray-worker=N

  tensorboard:
    image: ${CLIMB_IMAGE:-climb-rl:0.2.0}
    command: [tensorboard, --logdir=/runs, --bind_all, --port=6006]
    ulimits: *ulimits
    ports:
      - "127.0.0.1:${CLIMB_TENSORBOARD_PORT:-6006}:6006"
    volumes:
      - ${CLIMB_RUNS:-runs}:/runs:ro
    depends_on: [ray-head]

volumes:
  runs: {}
  ray-auth: {}
