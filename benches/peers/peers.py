"""KISS-ICP and small_gicp (single thread) next to egomap on the same files.

Run through `benches/peers/run.sh`, which makes the virtual environment, runs egomap on the same
BALM frames and passes its trajectories and figures. Prints:
- BALM 24-41 at every frame, every 2nd and every 3rd frame, no prior: per tool the steps within
  5 cm / 0.5 deg of the reference (k of n), the RPE median and the median time per frame;
- the fast_gicp pair: time and error against relative.txt, small_gicp next to egomap `align`.
"""

import json
import pathlib
import sys
import time

import numpy as np

FIRST, LAST = 24, 41
STEPS = (1, 2, 3)
OK_M, OK_DEG = 0.05, 0.5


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
    """`(T_world_lidar, stamp)` per pose of BALM's `alidarPose.csv` (stamp in the 4th row)."""
    rows = [list(map(float, filter(None, line.strip().split(","))))
            for line in pathlib.Path(path).read_text().splitlines() if line.strip()]
    poses = []
    for k in range(0, len(rows) - 3, 4):
        m = np.array(rows[k:k + 4])
        stamp = m[3, 3]
        m[3] = [0, 0, 0, 1]
        poses.append((m, stamp))
    return poses


def read_tum(path):
    """`{stamp: T_world_sensor}` of a TUM trajectory (`t x y z qx qy qz qw`)."""
    poses = {}
    for line in pathlib.Path(path).read_text().splitlines():
        if not line.strip() or line.startswith("#"):
            continue
        t, x, y, z, qx, qy, qz, qw = map(float, line.split())
        m = np.identity(4)
        m[:3, :3] = quaternion_matrix(qx, qy, qz, qw)
        m[:3, 3] = [x, y, z]
        poses[t] = m
    return poses


def quaternion_matrix(x, y, z, w):
    n = np.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def rel_error(a, b):
    """`(m, deg)` of `inv(a) b`."""
    e = np.linalg.inv(a) @ b
    angle = np.degrees(np.arccos(np.clip((np.trace(e[:3, :3]) - 1) / 2, -1, 1)))
    return np.linalg.norm(e[:3, 3]), angle


def frames(step):
    return list(range(FIRST, LAST + 1, step))


def score(truth, est, times_ms):
    """One table cell from per-frame reference and estimated poses (`None`: no estimate; a step
    touching it counts as wrong) and the time per frame of every frame but the first."""
    errs = []
    for k in range(len(truth) - 1):
        if est[k] is None or est[k + 1] is None:
            errs.append((np.inf, np.inf))
            continue
        errs.append(rel_error(np.linalg.inv(truth[k]) @ truth[k + 1],
                              np.linalg.inv(est[k]) @ est[k + 1]))
    ok = sum(1 for t, r in errs if t <= OK_M and r <= OK_DEG)
    return {"ok": ok, "n": len(errs), "t": float(np.median([e[0] for e in errs])),
            "r": float(np.median([e[1] for e in errs])), "ms": float(np.median(times_ms))}


def kiss_icp(balm, step, gt):
    """KISS-ICP with its defaults (one thread, no deskew: the frames have no point times)."""
    from kiss_icp.config import KISSConfig
    from kiss_icp.kiss_icp import KissICP

    config = KISSConfig()
    config.data.max_range = 100.0
    config.data.deskew = False
    config.registration.max_num_threads = 1
    config.mapping.voxel_size = config.data.max_range / 100.0  # what load_config derives
    odom = KissICP(config)
    times, est = [], []
    for i in frames(step):
        frame = read_pcd_xyz(balm / f"full{i}.pcd")
        t0 = time.perf_counter()
        odom.register_frame(frame, np.zeros(len(frame)))
        times.append((time.perf_counter() - t0) * 1e3)
        est.append(np.array(odom.last_pose))
    return score([gt[i][0] for i in frames(step)], est, times[1:])


def small_gicp_pairwise(balm, step, gt):
    """small_gicp GICP of each frame against the one before, from identity (its `align`
    defaults: 0.25 m downsampling, 1 m correspondences); time per pair."""
    import small_gicp

    clouds = [read_pcd_xyz(balm / f"full{i}.pcd") for i in frames(step)]
    est, times = [np.identity(4)], []
    for target, source in zip(clouds, clouds[1:]):
        t0 = time.perf_counter()
        result = small_gicp.align(target, source, registration_type="GICP", num_threads=1)
        times.append((time.perf_counter() - t0) * 1e3)
        est.append(est[-1] @ result.T_target_source)
    return score([gt[i][0] for i in frames(step)], est, times)


def small_gicp_odometry(balm, step, gt):
    """small_gicp as odometry, as its `kitti_odometry.py` example: each frame (0.25 m) against
    an incremental Gaussian voxel map (1 m), from the constant-velocity prediction."""
    import small_gicp

    voxelmap = small_gicp.GaussianVoxelMap(1.0)
    voxelmap.set_lru(horizon=100, clear_cycle=10)
    world_from_lidar, last_from_current = np.identity(4), np.identity(4)
    est, times = [], []
    for i in frames(step):
        raw = read_pcd_xyz(balm / f"full{i}.pcd")
        t0 = time.perf_counter()
        points, _ = small_gicp.preprocess_points(raw, 0.25, num_threads=1)
        if voxelmap.size() > 0:
            result = small_gicp.align(voxelmap, points, world_from_lidar @ last_from_current,
                                      num_threads=1)
            last_from_current = np.linalg.inv(world_from_lidar) @ result.T_target_source
            world_from_lidar = result.T_target_source
        voxelmap.insert(points, world_from_lidar)
        times.append((time.perf_counter() - t0) * 1e3)
        est.append(world_from_lidar.copy())
    return score([gt[i][0] for i in frames(step)], est, times[1:])


def egomap_run(runs, step, gt):
    """egomap `run` on a folder of the same frames: its trajectory matched by stamp, its median
    register + map update time."""
    out = pathlib.Path(runs) / f"every{step}"
    traj = read_tum(out / "trajectory.tum")
    metrics = json.loads((out / "metrics.json").read_text())
    est = [next((p for t, p in traj.items() if abs(t - gt[i][1]) < 1e-3), None)
           for i in frames(step)]
    return score([gt[i][0] for i in frames(step)], est,
                 [metrics["register_and_update_ms"]["median"]])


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


def balm_table(balm, runs):
    gt = read_balm_poses(balm / "alidarPose.csv")
    tools = [("egomap run", egomap_run, runs), ("KISS-ICP", kiss_icp, balm),
             ("small_gicp pairwise", small_gicp_pairwise, balm),
             ("small_gicp odometry", small_gicp_odometry, balm)]
    print("BALM 24-41, no prior, one thread: steps within 5 cm / 0.5 deg, RPE median, "
          "median ms a frame")
    print(f"{'':22}" + "".join(f"{name:>30}" for name in
                               ("every frame", "every 2nd", "every 3rd")))
    cells = {}
    for name, run, arg in tools:
        row = [run(arg, step, gt) for step in STEPS]
        cells[name] = row
        text = [f"{c['ok']}/{c['n']} {c['t'] * 100:.2f} cm {c['r']:.3f}° {c['ms']:.0f} ms"
                for c in row]
        print(f"{name:22}" + "".join(f"{t:>30}" for t in text))
    return cells


def main():
    data = pathlib.Path(sys.argv[1])
    ours = json.loads(sys.argv[2])
    cells = balm_table(data / "balm_realworld", sys.argv[3])
    s_ms, s_t, s_r = small_gicp_pair(data / "fast_gicp_pair")
    print()
    print(f"{'fast_gicp pair':28}{'time ms':>10}{'trans m':>10}{'rot deg':>10}")
    print(f"{'small_gicp (1 thread)':28}{s_ms:10.1f}{s_t:10.4f}{s_r:10.3f}")
    print(f"{'egomap align':28}{ours['pair_ms']:10.1f}{ours['pair_t']:10.4f}{ours['pair_r']:10.3f}")
    k_ms, e_ms = cells["KISS-ICP"][0]["ms"], cells["egomap run"][0]["ms"]
    print(f"speed-up vs KISS-ICP (every frame): {k_ms / e_ms:.2f}x (goal 5x); "
          f"vs small_gicp on the pair: {s_ms / ours['pair_ms']:.2f}x (goal 3x)")


if __name__ == "__main__":
    main()
