#!/usr/bin/env bash
# Builds the `swarm` image from this repository's own files and nothing
# else (no registry is needed): FROM scratch, the `swarm` executable, and
# the shared libraries it loads at the paths the loader looks for them
# (none when the build is static: with the musl target installed, the
# release build is made for it).
#
# usage: deploy/build-image.sh [--tag TAG] [--binary PATH] [--no-strip]
#   --tag TAG      name of the image [swarm:latest]
#   --binary PATH  put this swarm executable in the image instead of
#                  building the release one (the tests use the one cargo
#                  built for them)
#   --no-strip     keep the executable's symbols
#
# The image's entry point is the executable: `docker run IMAGE run --preset
# quick --in-process`; `swarm compose` writes the services that use it.
set -euo pipefail

here=$(cd "$(dirname "$0")" && pwd)
root=$(dirname "$here")
tag=swarm:latest
binary=""
strip=1
while [ $# -gt 0 ]; do
    case "$1" in
        --tag) tag=${2:?--tag needs a value}; shift 2 ;;
        --binary) binary=${2:?--binary needs a path}; shift 2 ;;
        --no-strip) strip=0; shift ;;
        -h|--help) sed -n '2,18p' "$0"; exit 0 ;;
        *) echo "error: unknown argument '$1' (see --help)" >&2; exit 2 ;;
    esac
done

if [ -z "$binary" ]; then
    target_dir=${CARGO_TARGET_DIR:-$root/target}
    case "$target_dir" in /*) ;; *) target_dir=$root/$target_dir ;; esac
    musl="$(uname -m)-unknown-linux-musl"
    if rustup target list --installed 2>/dev/null | grep -qx "$musl"; then
        (cd "$root" && cargo build --release --locked -p launch --bin swarm --target "$musl")
        binary=$target_dir/$musl/release/swarm
    else
        (cd "$root" && cargo build --release --locked -p launch --bin swarm)
        binary=$target_dir/release/swarm
    fi
fi
[ -x "$binary" ] || { echo "error: '$binary' is not an executable" >&2; exit 1; }

context=$(mktemp -d)
log=$(mktemp)
trap 'rm -rf "$context" "$log"' EXIT
mkdir -p "$context/rootfs/tmp"
chmod 1777 "$context/rootfs/tmp"
cp "$binary" "$context/rootfs/swarm"
if [ "$strip" = 1 ] && command -v strip >/dev/null; then
    strip "$context/rootfs/swarm" || echo "note: could not strip $binary; it goes in as it is" >&2
fi
# Every library the loader resolves (`libc.so.6 => /lib/... (0x...)`) and
# the loader itself (`/lib64/ld-linux-x86-64.so.2 (0x...)`); a static
# executable has none.
if ldd "$binary" >/dev/null 2>&1; then
    if ldd "$binary" | grep -q 'not found'; then
        echo "error: $binary needs libraries this machine lacks:" >&2
        ldd "$binary" | grep 'not found' >&2
        exit 1
    fi
    for lib in $(ldd "$binary" | awk '/=>/ { print $3 } !/=>/ && $1 ~ /^\// { print $1 }'); do
        mkdir -p "$context/rootfs$(dirname "$lib")"
        cp -L "$lib" "$context/rootfs$lib"
    done
fi
cat > "$context/Dockerfile" <<'DOCKERFILE'
FROM scratch
COPY rootfs/ /
ENTRYPOINT ["/swarm"]
DOCKERFILE
# The classic builder: it needs no buildx plugin (its deprecation notice is
# shown only when the build fails).
if ! DOCKER_BUILDKIT=0 docker build --quiet --tag "$tag" "$context" >"$log" 2>&1; then
    cat "$log" >&2
    exit 1
fi
size=$(docker image inspect --format '{{.Size}}' "$tag")
echo "built $tag from $binary: $((size / 1000000)) MB"
