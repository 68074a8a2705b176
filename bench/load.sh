#!/usr/bin/env bash
# Load check of the map service on loopback (run by hand, never in CI, never
# next to a build): the single-route endpoint while a map is being processed
# (target: >= 5000 requests/s, p99 < 10 ms on the 2-core machine), and upload
# throughput to local disk (target: >= 200 MB/s).
#
#   cargo build --release --features rerun -p orchard-server && bash bench/load.sh
#
# Needs the load generator `oha` (found on PATH, in ~/.cargo/bin, in
# target/tools/bin, or named by OHA=...; otherwise the script installs oha
# 1.17.0, the newest that builds with this toolchain, into target/tools with
# `cargo install`), curl and python3. Every request goes to
# 127.0.0.1; each load run is bounded in requests and time. The server runs
# with its defaults (rate limit on, INFO request logs to a file), one worker.
# DURATION (default 10s), CONNECTIONS (default 32) and RATE (requests/s
# offered in the target run, default 5000) tune the route runs.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=target/release/orchard
duration=${DURATION:-10s}
connections=${CONNECTIONS:-32}
rate=${RATE:-5000}
oha=${OHA:-$(command -v oha || true)}
oha_version=1.17.0
for candidate in "$HOME/.cargo/bin/oha" target/tools/bin/oha; do
  [[ -n "$oha" ]] || { [[ -x "$candidate" ]] && oha=$candidate; }
done
if [[ -z "$oha" ]]; then
  echo "installing oha $oha_version into target/tools (once; a few minutes)" >&2
  cargo install oha --version "$oha_version" --root target/tools >&2
  oha=target/tools/bin/oha
fi
[[ -x "$bin" ]] || { echo "build first: cargo build --release --features rerun -p orchard-server" >&2; exit 1; }
running=$(pgrep -c rustc || true)
[[ "$running" == 0 ]] || echo "warning: $running rustc processes are running; figures will be low" >&2
work=$(mktemp -d)
port=$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
base="http://127.0.0.1:$port"
"$bin" serve --bind "127.0.0.1:$port" --data-dir "$work/data" --workers 1 >"$work/serve.log" 2>&1 &
pid=$!
trap 'kill "$pid" 2>/dev/null || true; wait "$pid" 2>/dev/null || true; rm -rf "$work"' EXIT
for _ in $(seq 100); do curl -sf "$base/v1/health" >/dev/null && break; sleep 0.1; done
curl -sf "$base/v1/health" >/dev/null || { echo "the server did not start:" >&2; cat "$work/serve.log" >&2; exit 1; }

field() { python3 -c 'import json,sys; print(json.loads(sys.argv[1])[sys.argv[2]])' "$1" "$2"; }
job_state() { curl -sf "$base/v1/jobs/$1" | python3 -c 'import json,sys; j = json.load(sys.stdin); print(j["state"], j.get("stage"), j.get("progress"))'; }
# Waits for a job to succeed (at most $2 seconds).
wait_job() {
  for _ in $(seq $(($2 * 2))); do
    case $(job_state "$1") in
      succeeded*) return 0 ;;
      failed* | cancelled*) echo "job $1 ended: $(curl -sf "$base/v1/jobs/$1")" >&2; exit 1 ;;
    esac
    sleep 0.5
  done
  echo "job $1 did not finish in $2 s" >&2
  exit 1
}
# Uploads a file and prints the answer's JSON; the throughput goes to stderr.
upload() {
  curl -sf -o "$work/answer.json" -w '%{size_upload} %{time_total}\n' --data-binary @"$1" \
    -H 'content-type: application/octet-stream' "$base/v1/maps?name=$2" |
    awk -v f="$1" '{ printf "upload %s: %d bytes in %.3f s = %.0f MB/s\n", f, $1, $2, $1 / $2 / 1e6 }' >&2
  cat "$work/answer.json"
}

echo "== maps: a small one to route on, a large one to keep a worker busy"
"$bin" synth --family structured --seed 3 --size 60 --out "$work/small" >/dev/null 2>&1
"$bin" synth --family structured --seed 4 --size 100 --out "$work/large" >/dev/null 2>&1
ls -l "$work/small/map.pcd" "$work/large/map.pcd"

echo "== upload throughput (the small map is validated whole before the answer, the large one by a sample)"
small=$(upload "$work/small/map.pcd" small)
map_id=$(field "$small" map_id)
wait_job "$(field "$small" job_id)" 600

echo "== route query: a corridor end to the tree farthest from it"
query=$(curl -sf "$base/v1/maps/$map_id/graph" | python3 -c '
import json, sys
g = json.load(sys.stdin); o = g["origin"]
start = next(n for n in g["nodes"] if n["kind"] == "corridor_end")["pose"]
far = lambda n: (n["pose"]["x"] - start["x"]) ** 2 + (n["pose"]["y"] - start["y"]) ** 2
acc = max((n for n in g["nodes"] if n["kind"] == "access"), key=far)
print(json.dumps({"start": {"x": start["x"] + o[0], "y": start["y"] + o[1], "heading": start["heading"]},
                  "goal": {"tree": {"tree_id": acc["tree_id"], "side": acc["side"]}}}))')
route=(-m POST -H 'content-type: application/json' -d "$query" "$base/v1/maps/$map_id/routes")
status=$(curl -s -o "$work/route.json" -w '%{http_code}' -X POST -H 'content-type: application/json' -d "$query" "$base/v1/maps/$map_id/routes")
[[ "$status" == 200 ]] || { echo "the route query answers $status: $(cat "$work/route.json")" >&2; exit 1; }
python3 -c '
import json, sys
r = json.load(open(sys.argv[1]))
print("route:", len(r["poses"]), "poses,", round(r["length_m"], 1), "m,", len(r["edge_ids"]), "edges")' "$work/route.json"

echo "== route load with no job running (baseline: as fast as $connections connections go, 5 s)"
"$oha" --no-tui -z 5s -c "$connections" "${route[@]}"

large=$(upload "$work/large/map.pcd" large)
large_job=$(field "$large" job_id)
for _ in $(seq 100); do [[ $(job_state "$large_job") == running* ]] && break; sleep 0.1; done
echo "== route load while the large map is processed: $rate requests/s offered ($duration, $connections connections, latency corrected); job before: $(job_state "$large_job")"
"$oha" --no-tui -z "$duration" -c "$connections" -q "$rate" --latency-correction "${route[@]}"
echo "== route load while the large map is processed: as fast as $connections connections go ($duration); job before: $(job_state "$large_job")"
"$oha" --no-tui -z "$duration" -c "$connections" "${route[@]}"
after=$(job_state "$large_job")
echo "job after: $after"
[[ "$after" == running* ]] || echo "warning: the large map's job was not running until the end of the load" >&2
