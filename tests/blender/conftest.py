"""Fixtures of the Blender import checks: the outputs a user would take into Blender,
made by this build's `shapeshift` ($SHAPESHIFT_BIN) from its own synthetic character,
and a clean Blender scene per test with the glTF importer's warnings and errors kept.
"""
import json
import logging
import os
import pathlib
import struct
import subprocess

import bpy
import numpy as np
import pytest

BIN = os.environ.get("SHAPESHIFT_BIN", "target/release/shapeshift")
POSES = ["pose-0.glb", "pose-1.glb", "pose-2.glb"]
# Frames of the pair 1 → 2 in the frames and animation outputs; keys of the rig.
FRAMES = 5
RIG_KEYS = [0, 2, 1]
RIG_FRAMES = 25
# The in-between of poses 1 and 2 at δ = ½ as a blend: frame 2 of the pair's five.
BLEND = "0,0.5,0.5"
BLEND_FRAME = 2


def shapeshift(*args, cwd):
    """Runs the CLI; fails the fixture with its output when it fails."""
    out = subprocess.run([BIN, *map(str, args)], cwd=cwd, capture_output=True, text=True)
    assert out.returncode == 0, f"shapeshift {' '.join(map(str, args))}:\n{out.stdout}\n{out.stderr}"
    return out.stdout


@pytest.fixture(scope="session")
def outputs(tmp_path_factory):
    """Every kind of glb the service writes, with the OBJ frames it must equal."""
    d = tmp_path_factory.mktemp("outputs")
    shapeshift("demo", "--out-dir", "demo", cwd=d)
    poses = [f"demo/{p}" for p in POSES]
    shapeshift("extract", *poses, "--out", "config.json", "--colors", "components.glb", cwd=d)
    common = [*poses, "--config", "config.json"]
    pair = ["--from", 1, "--to", 2, "--frames", FRAMES]
    shapeshift("interpolate", *common, *pair, "--out", "animation.glb", cwd=d)
    shapeshift("interpolate", *common, *pair, "--out-dir", "frames-glb", "--format", "glb", cwd=d)
    shapeshift("interpolate", *common, *pair, "--out-dir", "frames-obj", cwd=d)
    shapeshift("blend", *common, "--weights", BLEND, "--out", "blend.glb", cwd=d)
    for p in range(len(POSES)):
        # A pose's own frame (δ = 0 of the pair p → p) is the pose, welded, as OBJ.
        shapeshift("interpolate", *common, "--from", p, "--to", p, "--frames", 1,
                   "--out-dir", f"pose-{p}", cwd=d)
    keys = ",".join(map(str, RIG_KEYS))
    shapeshift("rig", *common, "--keys", keys, "--frames", RIG_FRAMES, "--out", "rig.glb", cwd=d)
    # The textured asset (UVs, a PNG texture, a second mesh, the poses as morph targets)
    # through the service: its frames written into the asset.
    shapeshift("interpolate", "demo/textured.glb", *pair, "--out", "textured-animation.glb", cwd=d)
    shapeshift("interpolate", "demo/textured.glb", *pair, "--out-dir", "textured-obj", cwd=d)
    return d


def read_obj(path):
    """An OBJ's vertex positions, [V, 3]."""
    vs = [line.split()[1:4] for line in open(path) if line.startswith("v ")]
    return np.array(vs, dtype=float)


def glb_json(path):
    """The JSON chunk of a glb."""
    data = pathlib.Path(path).read_bytes()
    length, kind = struct.unpack_from("<II", data, 12)
    assert kind == 0x4E4F534A, f"{path}: first chunk is not JSON"
    return json.loads(data[20:20 + length])


class Reports(logging.Handler):
    """The glTF importer's warnings and errors (its report to the user)."""

    def __init__(self):
        super().__init__(logging.WARNING)
        self.records = []

    def emit(self, record):
        self.records.append(f"{record.levelname}: {record.getMessage()}")


@pytest.fixture
def blender():
    """An empty scene; `blender.load(path)` imports a glb and returns the importer's
    warnings and errors."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    reports = Reports()
    loggers = [logging.getLogger(n) for n in ("glTFImporter", "glTFImporter_errors")]
    for lg in loggers:
        lg.addHandler(reports)

    class Scene:
        def load(self, path):
            reports.records.clear()
            try:
                result = bpy.ops.import_scene.gltf(filepath=str(path))
            except RuntimeError as e:  # an error the operator reports ends it
                return [*reports.records, f"ERROR: {e}"]
            assert result == {"FINISHED"}, f"{path}: import {result}"
            return list(reports.records)

    yield Scene()
    for lg in loggers:
        lg.removeHandler(reports)


def to_gltf(co):
    """Blender's Z-up world coordinates back to glTF's (and OBJ's) Y-up ones."""
    return np.stack([co[:, 0], co[:, 2], -co[:, 1]], axis=1)


def evaluated(obj, frame=None):
    """`obj`'s vertex positions as Blender evaluates them (modifiers, armature, shape
    keys, animation) at scene frame `frame`, in glTF coordinates."""
    scene = bpy.context.scene
    if frame is not None:
        scene.frame_set(frame)
    dg = bpy.context.evaluated_depsgraph_get()
    ev = obj.evaluated_get(dg)
    mesh = ev.to_mesh()
    co = np.empty(len(mesh.vertices) * 3)
    mesh.vertices.foreach_get("co", co)
    ev.to_mesh_clear()
    co = co.reshape(-1, 3)
    m = np.array(ev.matrix_world)
    co = co @ m[:3, :3].T + m[:3, 3]
    return to_gltf(co)


def rest(obj):
    """`obj`'s own vertex positions (the base mesh, no deformation), glTF coordinates."""
    co = np.empty(len(obj.data.vertices) * 3)
    obj.data.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3)
    m = np.array(obj.matrix_world)
    return to_gltf(co @ m[:3, :3].T + m[:3, 3])


def nearest(points, targets):
    """For each point, the index of its nearest target and the distance (brute force
    in blocks: a few thousand vertices)."""
    idx = np.empty(len(points), dtype=np.int64)
    dist = np.empty(len(points))
    t2 = (targets ** 2).sum(1)
    for a in range(0, len(points), 1024):
        p = points[a:a + 1024]
        d2 = (p ** 2).sum(1)[:, None] - 2 * p @ targets.T + t2[None, :]
        k = d2.argmin(1)
        idx[a:a + 1024] = k
        dist[a:a + 1024] = np.sqrt(np.maximum(d2[np.arange(len(p)), k], 0))
    return idx, dist


def diagonal(points):
    return float(np.linalg.norm(points.max(0) - points.min(0)))


def with_json(path, out, edit):
    """A copy of glb `path` at `out` with its JSON chunk changed by `edit(json)`."""
    data = pathlib.Path(path).read_bytes()
    length, _ = struct.unpack_from("<II", data, 12)
    doc = json.loads(data[20:20 + length])
    edit(doc)
    text = json.dumps(doc, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    rest_ = data[20 + length:]
    total = 12 + 8 + len(text) + len(rest_)
    pathlib.Path(out).write_bytes(
        data[:8] + struct.pack("<I", total) + struct.pack("<II", len(text), 0x4E4F534A) + text + rest_)
    return out
