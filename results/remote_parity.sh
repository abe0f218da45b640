#!/usr/bin/env bash
# `host eval --remote` against in-process `host eval` on the same episodes: starts `host serve`,
# plays the selection both ways and compares the two JSON reports with every `*_ms` field removed.
#   bash results/remote_parity.sh        (LTM-H, `motion`, 4 validation episodes; ~1.5 min)
set -euo pipefail
cd "$(dirname "$0")/.."
H=target/release/host
cargo build -q --release -p ltm-host
sel=(--tasks drawer-close,button-top --cameras corner_left --seeds 50..52)
pol=(--policy ltm-h --model motion)
port=$((20000 + RANDOM % 20000))
tmp=$(mktemp -d)
$H serve "${pol[@]}" --listen "127.0.0.1:$port" > "$tmp/serve.log" 2>&1 &
srv=$!
trap 'kill $srv 2>/dev/null; rm -rf "$tmp"' EXIT
for _ in $(seq 100); do grep -q serving "$tmp/serve.log" && break; sleep 0.2; done
$H eval --remote "ws://127.0.0.1:$port" "${sel[@]}" --threads 1 --json "$tmp/remote.json" | tail -2
$H eval "${pol[@]}" "${sel[@]}" --threads 1 --json "$tmp/local.json" | tail -2
python3 - "$tmp/local.json" "$tmp/remote.json" <<'PY'
import json, sys
def strip(o):
    if isinstance(o, dict):
        return {k: strip(v) for k, v in o.items() if not k.endswith("_ms")}
    return [strip(v) for v in o] if isinstance(o, list) else o
a, b = (strip(json.load(open(p))) for p in sys.argv[1:3])
print(f"{len(a['episodes'])} episodes: the reports are", "identical apart from timings" if a == b else "DIFFERENT")
sys.exit(0 if a == b else 1)
PY
