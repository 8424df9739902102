#!/usr/bin/env bash
# Build a stand-in for the Dockerfile's default base (python:3.11-slim-bookworm) without any registry:
# Debian bookworm (minbase) with Python 3.11, venv and CA certificates, from debootstrap, imported into
# the local containers-storage as BASE_IMAGE. For machines that reach apt mirrors but no container
# registry; docker/smoke.sh calls it when BASE_IMAGE is missing. Needs root, debootstrap and podman.
#
#   docker/make-base.sh [BASE_IMAGE]          default localhost/climb-base:bookworm-py311
#   DEBIAN_MIRROR=http://deb.debian.org/debian (default)
set -euo pipefail
BASE_IMAGE=${1:-${BASE_IMAGE:-localhost/climb-base:bookworm-py311}}
MIRROR=${DEBIAN_MIRROR:-http://deb.debian.org/debian}
PODMAN=(podman ${PODMAN_STORAGE_ARGS:-})

if "${PODMAN[@]}" image exists "$BASE_IMAGE"; then
    echo "make-base: $BASE_IMAGE exists"
    exit 0
fi
root=$(mktemp -d /var/tmp/climb-base.XXXXXX)
trap 'rm -rf "$root"' EXIT
start=$(date +%s)
# python3-venv brings ensurepip (pip + setuptools wheels); ca-certificates for HTTPS to package indexes
debootstrap --variant=minbase --include=python3,python3-venv,ca-certificates \
    bookworm "$root/rootfs" "$MIRROR" > "$root/debootstrap.log" 2>&1 \
    || { tail -20 "$root/debootstrap.log"; exit 1; }
# what python:3.11-slim also gives: a `python` command; no apt lists or caches in the image
ln -sf python3 "$root/rootfs/usr/bin/python"
python_version=$(chroot "$root/rootfs" python3 --version 2>&1)
rm -rf "$root"/rootfs/var/lib/apt/lists/* "$root"/rootfs/var/cache/apt/archives/*.deb
tar -C "$root/rootfs" --numeric-owner -cf - . \
    | "${PODMAN[@]}" import --change 'ENV LANG=C.UTF-8' --change 'CMD ["python3"]' - "$BASE_IMAGE" >/dev/null
echo "make-base: $BASE_IMAGE built in $(( $(date +%s) - start )) s ($python_version)"
