#!/usr/bin/env bash
# Side-by-side comparison on the same files, single thread:
#   KISS-ICP on the 18 BALM keyframes (time per frame, RPE median),
#   small_gicp GICP on the fast_gicp pair (time, error against relative.txt),
#   egomap `run` and `align` on the same files.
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
BIN=target/release/egomap
OUT=$(mktemp -d)
"$BIN" run "$DATA/balm_realworld" --out "$OUT/balm" --gt "$DATA/balm_realworld/alidarPose.csv" --gt-format balm >/dev/null
PAIR_MS=()
for _ in 1 2 3 4 5; do
    "$BIN" align "$DATA/fast_gicp_pair/251371071.pcd" "$DATA/fast_gicp_pair/251370668.pcd" --json > "$OUT/pair.json"
    PAIR_MS+=("$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["time_ms"])' "$OUT/pair.json")")
done
OURS=$("$VENV/bin/python" - "$OUT/balm/metrics.json" "$OUT/pair.json" "$DATA/fast_gicp_pair/relative.txt" "${PAIR_MS[@]}" <<'PY'
import json, sys, numpy as np
m = json.load(open(sys.argv[1]))
pair = json.load(open(sys.argv[2]))
ref = np.loadtxt(sys.argv[3])
e = np.linalg.inv(ref) @ np.array(pair["T_target_source"])
rot = np.degrees(np.arccos(np.clip((np.trace(e[:3, :3]) - 1) / 2, -1, 1)))
print(json.dumps({
    "balm_ms": m["register_and_update_ms"]["median"], "balm_t": m["rpe_trans_median_m"],
    "balm_r": m["rpe_rot_median_deg"], "pair_ms": float(np.median([float(x) for x in sys.argv[4:]])),
    "pair_t": float(np.linalg.norm(e[:3, 3])), "pair_r": float(rot)}))
PY
)
"$VENV/bin/python" benches/peers/peers.py "$DATA" "$OURS"
rm -rf "$OUT"
