#!/usr/bin/env bash
# Regenerates the README's screenshots of `swarm view`:
#   live.png    a distributed run of watch.toml watched with `swarm run --view`,
#               robot 1's agent SIGKILLed at iteration 3 (shown lost, then
#               retired in the ring panel)
#   replay.png  `swarm view RUN_DIR` replaying that run's final evaluations
# Needs Debian's chromium (apt-get install chromium) and curl.
# Usage: docs/screenshots/regenerate.sh   (SWARM=path/to/swarm to use a built one)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
cd "$here/../.."
if [ -z "${SWARM:-}" ]; then
    cargo build --release --bin swarm
fi
swarm="${SWARM:-target/release/swarm}"
work="$(mktemp -d)"
pids=()
trap 'for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; rm -rf "$work"' EXIT
shot() { # URL FILE SETTLE_MS
    timeout 120 chromium --headless --no-sandbox --disable-gpu --hide-scrollbars --no-first-run \
        --user-data-dir="$work/chromium" --window-size=1200,900 --screenshot="$2" "$1?settle=$3" 2>/dev/null
}
wait_for() { # ADDRESS PATTERN
    for _ in $(seq 300); do
        if curl -sf "http://$1/state.json" | grep -q "$2"; then return 0; fi
        sleep 0.1
    done
    echo "the viewer at $1 never showed $2" >&2
    exit 1
}

"$swarm" run --config "$here/watch.toml" --quiet --out "$work/run" --port 17990 \
    --view 127.0.0.1:18990 --kill 1@3 &
pids+=($!)
wait_for 127.0.0.1:18990 '"ring":"retired"'
shot http://127.0.0.1:18990/ "$here/live.png" 4000
wait "${pids[0]}"

"$swarm" view "$work/run" --listen 127.0.0.1:18991 &
pids+=($!)
wait_for 127.0.0.1:18991 '"mode":"replay"'
shot http://127.0.0.1:18991/ "$here/replay.png" 6000
echo "wrote $here/live.png and $here/replay.png"
