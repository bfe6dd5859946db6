"""KISS-ICP and small_gicp (single thread) next to egomap on the same files.

Run through `benches/peers/run.sh`, which makes the virtual environment and passes the egomap
figures. Prints time and accuracy per tool and the ratios peer / egomap.
"""

import json
import pathlib
import sys
import time

import numpy as np


def read_pcd_xyz(path):
    """x, y, z of a PCD with `DATA binary` and float32 fields (the shared data's files)."""
    raw = pathlib.Path(path).read_bytes()
    end = raw.index(b"DATA binary") + len(b"DATA binary\n")
    header = raw[:end].decode()
    fields = header.split("FIELDS")[1].split("\n")[0].split()
    points = int(header.split("POINTS")[1].split("\n")[0])
    data = np.frombuffer(raw[end:end + points * 4 * len(fields)], dtype=np.float32)
    data = data.reshape(points, len(fields))
    xyz = data[:, [fields.index("x"), fields.index("y"), fields.index("z")]].astype(np.float64)
    return xyz[np.isfinite(xyz).all(axis=1)]


def read_balm_poses(path):
    rows = [list(map(float, filter(None, line.strip().split(","))))
            for line in pathlib.Path(path).read_text().splitlines() if line.strip()]
    poses = []
    for k in range(0, len(rows) - 3, 4):
        m = np.array(rows[k:k + 4])
        m[3] = [0, 0, 0, 1]
        poses.append(m)
    return poses


def rel_error(a, b):
    e = np.linalg.inv(a) @ b
    angle = np.degrees(np.arccos(np.clip((np.trace(e[:3, :3]) - 1) / 2, -1, 1)))
    return np.linalg.norm(e[:3, 3]), angle


def kiss_icp_balm(balm):
    from kiss_icp.config import KISSConfig
    from kiss_icp.kiss_icp import KissICP

    config = KISSConfig()
    config.data.max_range = 100.0
    config.data.deskew = False
    config.registration.max_num_threads = 1
    config.mapping.voxel_size = config.data.max_range / 100.0  # what load_config derives
    odom = KissICP(config)
    gt = read_balm_poses(balm / "alidarPose.csv")
    times, est = [], []
    for i in range(24, 42):
        frame = read_pcd_xyz(balm / f"full{i}.pcd")
        t0 = time.perf_counter()
        odom.register_frame(frame, np.zeros(len(frame)))
        times.append((time.perf_counter() - t0) * 1e3)
        est.append(np.array(odom.last_pose))
    errs = [rel_error(np.linalg.inv(gt[24 + k]) @ gt[25 + k], np.linalg.inv(est[k]) @ est[k + 1])
            for k in range(len(est) - 1)]
    return np.median(times[1:]), np.median([e[0] for e in errs]), np.median([e[1] for e in errs])


def small_gicp_pair(pair):
    import small_gicp

    target = read_pcd_xyz(pair / "251370668.pcd")
    source = read_pcd_xyz(pair / "251371071.pcd")
    reference = np.loadtxt(pair / "relative.txt")
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        result = small_gicp.align(target, source, registration_type="GICP", num_threads=1,
                                  downsampling_resolution=0.25)
        times.append((time.perf_counter() - t0) * 1e3)
    dt, dr = rel_error(reference, result.T_target_source)
    return np.median(times), dt, dr


def main():
    data = pathlib.Path(sys.argv[1])
    ours = json.loads(sys.argv[2])
    k_ms, k_t, k_r = kiss_icp_balm(data / "balm_realworld")
    s_ms, s_t, s_r = small_gicp_pair(data / "fast_gicp_pair")
    print(f"{'':28}{'time ms':>10}{'trans m':>10}{'rot deg':>10}")
    print(f"{'BALM  KISS-ICP (1 thread)':28}{k_ms:10.1f}{k_t:10.4f}{k_r:10.3f}")
    print(f"{'BALM  egomap':28}{ours['balm_ms']:10.1f}{ours['balm_t']:10.4f}{ours['balm_r']:10.3f}")
    print(f"{'pair  small_gicp (1 thread)':28}{s_ms:10.1f}{s_t:10.4f}{s_r:10.3f}")
    print(f"{'pair  egomap':28}{ours['pair_ms']:10.1f}{ours['pair_t']:10.4f}{ours['pair_r']:10.3f}")
    print(f"speed-up vs KISS-ICP: {k_ms / ours['balm_ms']:.2f}x (goal 5x); "
          f"vs small_gicp: {s_ms / ours['pair_ms']:.2f}x (goal 3x)")


if __name__ == "__main__":
    main()
