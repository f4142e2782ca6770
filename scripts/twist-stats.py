#!/usr/bin/python3
# Twist statistics of the local rotations in prepared datasets (.apds, docs/dataset-format.md):
# for each limb joint, the mean rotation angle and the mean and spread of its twist about its
# bone's rest direction (swing-twist decomposition). Shows retargeting convention gaps between
# datasets: a large constant twist (small spread) is a rig's frame convention, not motion.
# Needs python3-numpy. Usage: scripts/twist-stats.py A.apds [B.apds ...] [--max-sequences N]
import argparse, json, struct
import numpy as np

# SMPL-22 rest joint positions and parents (src/core/skeleton.cc).
REST = np.array([
    [-0.001795, -0.223333, 0.028219], [0.067725, -0.314740, 0.021404], [-0.069466, -0.313855, 0.023899],
    [-0.004328, -0.114370, 0.001523], [0.102001, -0.689938, 0.016908], [-0.107756, -0.696424, 0.015049],
    [0.001159, 0.020810, 0.002615], [0.088406, -1.087899, -0.026785], [-0.091982, -1.094839, -0.027263],
    [0.002616, 0.073732, 0.028040], [0.114764, -1.143690, 0.092503], [-0.117354, -1.142983, 0.096085],
    [-0.000162, 0.287603, -0.014817], [0.081461, 0.195482, -0.006050], [-0.079143, 0.192565, -0.010575],
    [0.004990, 0.352572, 0.036532], [0.172438, 0.225951, -0.014918], [-0.175155, 0.225116, -0.019719],
    [0.432050, 0.213179, -0.042374], [-0.428897, 0.211787, -0.041119], [0.681284, 0.222165, -0.043545],
    [-0.684196, 0.219560, -0.046679]])
PARENTS = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19]
NAMES = ["pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
         "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar",
         "right_collar", "head", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
         "left_wrist", "right_wrist"]
CHILD = {1: 4, 2: 5, 4: 7, 5: 8, 7: 10, 8: 11, 13: 16, 14: 17, 16: 18, 17: 19, 18: 20, 19: 21, 12: 15}
JOINTS = [1, 2, 4, 5, 7, 8, 13, 14, 16, 17, 18, 19, 20, 21, 15]


def local_rotations(path, max_sequences):
    b = open(path, "rb").read()
    if b[:8] != b"APDSET01":
        raise SystemExit(f"{path}: not a prepared dataset (magic {b[:8]!r})")
    n = struct.unpack("<Q", b[8:16])[0]
    h = json.loads(b[16:16 + n])
    arrays = [(a[0], a[1]) for a in h["arrays"]]  # [name, width] pairs, in file order
    out = []
    for s in h["sequences"][:max_sequences or None]:
        o = 16 + n + 4 * s["offset"]
        for name, w in arrays:
            if name == "local_aa":
                out.append(np.frombuffer(b, "<f4", s["frames"] * w, o).reshape(-1, 22, 3))
            o += 4 * s["frames"] * w
    return np.concatenate(out).astype(np.float64)


def twist_deg(aa, axis):
    angle = np.linalg.norm(aa, axis=-1)
    half = angle / 2
    v = np.sin(half)[:, None] * aa / np.maximum(angle, 1e-12)[:, None]  # quaternion vector part
    return np.degrees(2 * np.arctan2(v @ axis, np.cos(half)))


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("datasets", nargs="+")
    ap.add_argument("--max-sequences", type=int, default=0)
    a = ap.parse_args()
    for path in a.datasets:
        aa = local_rotations(path, a.max_sequences)
        print(f"{path}: {aa.shape[0]} frames")
        print(f"  {'joint':<15} {'angle':>7} {'twist':>7} {'sd':>6}  (deg)")
        for j in JOINTS:
            c = CHILD.get(j)
            axis = REST[c] - REST[j] if c is not None else REST[j] - REST[PARENTS[j]]
            t = twist_deg(aa[:, j], axis / np.linalg.norm(axis))
            ang = np.degrees(np.linalg.norm(aa[:, j], axis=-1))
            print(f"  {NAMES[j]:<15} {ang.mean():7.1f} {t.mean():7.1f} {t.std():6.1f}")


if __name__ == "__main__":
    main()
