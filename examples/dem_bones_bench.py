"""Dem Bones (SSDR, py-dem-bones) on the poses `examples/rig_bench.rs` wrote, with the
same joint count as shapeshift's rig: reconstruction RMSE of the input poses and time.

    python3 -m venv /tmp/db && /tmp/db/bin/pip install py-dem-bones numpy
    cargo run --release --example rig_bench -- target/rig-bench
    /tmp/db/bin/python examples/dem_bones_bench.py target/rig-bench/cat.f32 JOINTS

Prints one JSON line: joints asked and kept, iterations, seconds, RMSE (the mesh's
units) and RMSE / bbox diagonal, as rig_bench prints for shapeshift.
"""

import json
import sys
import time

import numpy as np
import py_dem_bones as pdb


def read(path):
    raw = open(path, "rb").read()
    poses, vertices = np.frombuffer(raw[:8], dtype="<u4")
    n = int(poses) * int(vertices) * 3
    p = np.frombuffer(raw[8 : 8 + 4 * n], dtype="<f4").astype(np.float64)
    p = p.reshape(int(poses), int(vertices), 3)
    rest = 8 + 4 * n
    (t,) = np.frombuffer(raw[rest : rest + 4], dtype="<u4")
    tris = np.frombuffer(raw[rest + 4 : rest + 4 + 12 * int(t)], dtype="<u4").reshape(-1, 3)
    return p, tris


def main():
    path, joints = sys.argv[1], int(sys.argv[2])
    iters = int(sys.argv[3]) if len(sys.argv) > 3 else 30
    poses, tris = read(path)
    rest, frames = poses[0], poses  # the reference is also a frame, as the rig keys it
    d = pdb.DemBones()
    d.nIters = iters
    d.nInitIters = 10
    d.nTransIters = 5
    d.nWeightsIters = 3
    d.nnz = 4
    d.weightsSmooth = 1e-4
    d.nV = rest.shape[0]
    d.nB = joints
    d.nF = len(frames)
    d.nS = 1
    d.fStart = np.array([0, len(frames)], dtype=np.int32)
    d.subjectID = np.zeros(len(frames), dtype=np.int32)
    d.u = rest.T.copy()
    d.v = np.vstack([f.T for f in frames])
    d.fv = [list(map(int, t)) for t in tris]
    t = time.time()
    d.compute()
    seconds = time.time() - t
    lo, hi = rest.min(axis=0), rest.max(axis=0)
    rmse = float(d.rmse())
    print(json.dumps({
        "data": path, "poses": len(frames), "vertices": int(rest.shape[0]),
        "joints_asked": joints, "joints": int(d.nB), "iterations": iters,
        "seconds": seconds, "rmse": rmse,
        "rmse_over_diagonal": rmse / float(np.linalg.norm(hi - lo)),
    }))


if __name__ == "__main__":
    main()
