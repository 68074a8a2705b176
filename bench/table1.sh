#!/usr/bin/env bash
# The paper's Table 1, accuracy column: one 3D-ODN trained and evaluated per
# local-map size and grid (5/10/20 m x 64/128/256 cells). The speed columns
# come from `cargo bench -p orchard-core --bench detect` (table1/*).
#
#   bash bench/table1.sh                 # all nine cells
#   bash bench/table1.sh 10:128 20:64    # some of them
#
# MIN_POINTS=N sets the fewest points of a non-empty pillar (default: the
# training default); the weights' names then end in _mN. BLOCKS=a,b,c sets
# the basic blocks of stages C3, C4, C5 (default: the shipped [2, 2, 2]);
# names then end in _ba-b-c. KEEP=1,0.3,0.1,0.04 also evaluates each scene
# thinned to those fractions of its points (default 1: full density only);
# the per-density table is in NAME.eval.txt, the summary stays full density.
#
# Every cell gets the same training budget: 2000 local maps (drawn at random
# from the scenes' tiles), 4 epochs, batch 16, the shipped network shape and
# data recipe otherwise. 5 m and 10 m maps are cut from the same 42 scenes;
# a 40 m scene holds only 18 maps of 20 m, so that size gets 114 scenes to
# reach 2000. Maps slide by their side less a 2 m canopy (the paper's 10 m
# by 8 m). Evaluation: `orchard eval detect` on seeds 1003-1004 (never
# trained on), full density, every family; the pooled mIoU is over every
# tree of the ten scenes. Results go to $OUT (default /tmp/table1): weights,
# logs and summary.tsv. Run it on an otherwise idle machine: the minutes it
# reports are wall-clock.
set -euo pipefail
cd "$(dirname "$0")/.."

out=${OUT:-/tmp/table1}
tiles=${TILES:-2000}
epochs=${EPOCHS:-4}
min_points=${MIN_POINTS:-}
blocks=${BLOCKS:-}
keep=${KEEP:-1}
mkdir -p "$out"
# Training and evaluation need no Rerun: leave its ~400 crates out of the build.
cargo build --release -q -p orchard-server --no-default-features
bin="$out/orchard"
cp target/release/orchard "$bin"   # later builds do not touch the running binary

cells=("$@")
[ ${#cells[@]} -gt 0 ] || cells=(5:64 10:64 20:64 5:128 10:128 20:128 5:256 10:256 20:256)
[ -f "$out/summary.tsv" ] || printf 'size_m\tcells\ttrain_min\tval_miou\tmiou\tap50\tf1\tstructured\ttrellis\tgreenhouse\tupland\tunstructured\tmin_points\tblocks\n' > "$out/summary.tsv"

for cell in "${cells[@]}"; do
  size=${cell%%:*}; grid=${cell##*:}
  scenes=7; [ "$size" = 20 ] && scenes=19
  name="s${size}_r${grid}"
  extra=()
  if [ -n "$min_points" ]; then name="${name}_m$min_points"; extra+=(--min-points "$min_points"); fi
  if [ -n "$blocks" ]; then name="${name}_b${blocks//,/-}"; extra+=(--blocks "$blocks"); fi
  echo "== $size m, $grid cells: training"
  start=$(date +%s)
  "$bin" train --out "$out/$name.bin" --tile-size "$size" --cells "$grid" \
    --scenes "$scenes" --val-scenes 1 --max-tiles "$tiles" --epochs "$epochs" --minutes 600 "${extra[@]}" \
    2> "$out/$name.train.log"
  minutes=$(python3 -c "print(round(($(date +%s) - $start) / 60, 1))")
  echo "== $size m, $grid cells: evaluating (trained in $minutes min)"
  "$bin" eval detect --weights "$out/$name.bin" --seeds 1003,1004 --keep "$keep" > "$out/$name.eval.txt"
  python3 - "$out/$name" "$size" "$grid" "$minutes" >> "$out/summary.tsv" <<'PY'
import json, sys
base, size, grid, minutes = sys.argv[1:]
rows = {}
for line in open(base + ".eval.txt"):
    if " / 3d-odn" in line and "|" in line:
        name = line.split(" / ")[0].strip()
        rows[name] = line.split("|")[1].split()
meta = json.load(open(base + ".json"))
val = meta["training"]["best_epoch"]["val_miou"]
mp = str(meta["bev"]["min_points"])
blocks = "-".join(str(b) for b in meta["config"]["blocks"])
fam = [rows.get(f, ["nan"])[0] for f in ("structured", "trellis", "greenhouse", "upland", "unstructured")]
a = rows["all families"]
print("\t".join([size, grid, minutes, f"{val:.3f}", a[0], a[1], a[4], *fam, mp, blocks]))
PY
  tail -1 "$out/summary.tsv"
done
