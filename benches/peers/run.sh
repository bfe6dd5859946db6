#!/usr/bin/env bash
# Side-by-side comparison on the same files, single thread, no prior:
#   BALM 24-41 at every frame, every 2nd and every 3rd frame: egomap `run` (on a folder of
#   links to those frames), KISS-ICP, small_gicp pairwise from identity and small_gicp as
#   odometry (steps within 5 cm / 0.5 deg, RPE median, time per frame);
#   small_gicp GICP and egomap `align` on the fast_gicp pair (time, error against relative.txt).
# Usage: benches/peers/run.sh [DATA_DIR]   (default ../shared/data)
set -euo pipefail
cd "$(dirname "$0")/../.."
DATA="${1:-${EGOMAP_TEST_DATA:-$(cd .. && pwd)/shared/data}}"
VENV="${EGOMAP_PEERS_VENV:-target/peers-venv}"
export OMP_NUM_THREADS=1 TBB_NUM_THREADS=1
if [ ! -x "$VENV/bin/python" ]; then
    python3 -m venv "$VENV"
    "$VENV/bin/pip" install --quiet kiss-icp small-gicp numpy
fi
cargo build --release --no-default-features --bin egomap >/dev/null
BIN="${CARGO_TARGET_DIR:-target}/release/egomap"
OUT=$(mktemp -d)
trap 'rm -rf "$OUT"' EXIT
for STEP in 1 2 3; do
    mkdir "$OUT/frames$STEP"
    for I in $(seq 24 "$STEP" 41); do
        ln -s "$DATA/balm_realworld/full$I.pcd" "$OUT/frames$STEP/full$I.pcd"
    done
    "$BIN" run "$OUT/frames$STEP" --out "$OUT/every$STEP" --no-recording \
        --gt "$DATA/balm_realworld/alidarPose.csv" --gt-format balm >/dev/null
done
PAIR_MS=()
for _ in 1 2 3 4 5; do
    "$BIN" align "$DATA/fast_gicp_pair/251371071.pcd" "$DATA/fast_gicp_pair/251370668.pcd" --json > "$OUT/pair.json"
    PAIR_MS+=("$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["time_ms"])' "$OUT/pair.json")")
done
OURS=$("$VENV/bin/python" - "$OUT/pair.json" "$DATA/fast_gicp_pair/relative.txt" "${PAIR_MS[@]}" <<'PY'
import json, sys, numpy as np
pair = json.load(open(sys.argv[1]))
ref = np.loadtxt(sys.argv[2])
e = np.linalg.inv(ref) @ np.array(pair["T_target_source"])
rot = np.degrees(np.arccos(np.clip((np.trace(e[:3, :3]) - 1) / 2, -1, 1)))
print(json.dumps({
    "pair_ms": float(np.median([float(x) for x in sys.argv[3:]])),
    "pair_t": float(np.linalg.norm(e[:3, 3])), "pair_r": float(rot)}))
PY
)
"$VENV/bin/python" benches/peers/peers.py "$DATA" "$OURS" "$OUT"
