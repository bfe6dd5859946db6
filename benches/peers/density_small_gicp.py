"""small_gicp's GICP on the density experiment's pairs (benches/density.rs runs it).

Usage: density_small_gicp.py PAIRS_DIR JOBS_FILE. Each job line: `<tag> <16 numbers of the
initial T_target_source, row-major>`; the clouds are PAIRS_DIR/<tag>_{source,target}.bin
(little-endian f64 x y z). Prints per job the 16 numbers of the estimate and the time in ms.
Settings match egomap's: 0.1 m voxel subsampling, 10 neighbours, 1 m correspondences,
30 iterations, one thread.
"""
import sys
import time

import numpy as np
import small_gicp

pairs, jobs = sys.argv[1], sys.argv[2]
cache = {}


def cloud(tag, side):
    key = (tag, side)
    if key not in cache:
        cache[key] = np.fromfile(f"{pairs}/{tag}_{side}.bin", dtype="<f8").reshape(-1, 3)
    return cache[key]


for line in open(jobs):
    fields = line.split()
    if not fields:
        continue
    tag, init = fields[0], np.array([float(v) for v in fields[1:17]]).reshape(4, 4)
    source, target = cloud(tag, "source"), cloud(tag, "target")
    start = time.perf_counter()
    result = small_gicp.align(
        target,
        source,
        init,
        registration_type="GICP",
        downsampling_resolution=0.1,
        max_correspondence_distance=1.0,
        num_threads=1,
        max_iterations=30,
    )
    ms = (time.perf_counter() - start) * 1e3
    print(" ".join(f"{v:.12f}" for v in result.T_target_source.reshape(-1)), f"{ms:.3f}")
