#!/usr/bin/env bash
# Load check of the map service on loopback (run by hand, never in CI, never
# next to a build): the single-route endpoint while a map is being processed
# (target: >= 5000 requests/s, p99 < 10 ms on the 2-core machine), and upload
# throughput to local disk (target: >= 200 MB/s).
#
#   cargo build --release && bash bench/load.sh
#
# Needs `oha` (cargo install oha) and curl. Every request goes to 127.0.0.1;
# each load run is bounded in requests and time.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=target/release/orchard
command -v oha >/dev/null || { echo "install oha: cargo install oha" >&2; exit 1; }
work=$(mktemp -d)
port=$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
base="http://127.0.0.1:$port"
"$bin" serve --bind "127.0.0.1:$port" --data-dir "$work/data" --workers 1 --rate-limit 0 >"$work/serve.log" 2>&1 &
pid=$!
trap 'kill "$pid" 2>/dev/null || true; wait "$pid" 2>/dev/null || true; rm -rf "$work"' EXIT
until curl -sf "$base/v1/health" >/dev/null; do sleep 0.1; done

echo "== maps: a small one to route on, a large one to keep a worker busy"
"$bin" synth --family structured --seed 3 --size 60 --out "$work/small" >/dev/null
"$bin" synth --family structured --seed 4 --size 100 --out "$work/large" >/dev/null
small=$(curl -sf --data-binary @"$work/small/map.pcd" -H 'content-type: application/octet-stream' "$base/v1/maps?name=small")
map_id=$(python3 -c 'import json,sys; print(json.loads(sys.argv[1])["map_id"])' "$small")
job_id=$(python3 -c 'import json,sys; print(json.loads(sys.argv[1])["job_id"])' "$small")
until curl -sf "$base/v1/jobs/$job_id" | grep -q '"state":"succeeded"'; do sleep 0.5; done

echo "== upload throughput (${work}/large/map.pcd, $(du -h "$work/large/map.pcd" | cut -f1))"
curl -s -o /dev/null -w 'upload: %{size_upload} bytes in %{time_total} s = %{speed_upload} bytes/s\n' \
  --data-binary @"$work/large/map.pcd" -H 'content-type: application/octet-stream' "$base/v1/maps?name=large"

echo "== route query: a corridor end to a tree, while the large map is processed"
query=$(curl -sf "$base/v1/maps/$map_id/graph" | python3 -c '
import json, sys
g = json.load(sys.stdin); o = g["origin"]
acc = next(n for n in g["nodes"] if n["kind"] == "access")
start = next(n for n in g["nodes"] if n["kind"] == "corridor_end")["pose"]
print(json.dumps({"start": {"x": start["x"] + o[0], "y": start["y"] + o[1], "heading": start["heading"]},
                  "goal": {"tree": {"tree_id": acc["tree_id"], "side": acc["side"]}}}))')
oha --no-tui -z 10s -c 32 -m POST -H 'content-type: application/json' -d "$query" "$base/v1/maps/$map_id/routes"
