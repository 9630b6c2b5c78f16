"""The add-on in headless Blender (PyPI `bpy`) against a real `shapeshift serve` on
127.0.0.1 ($SHAPESHIFT_BIN): objects built from the shared cat poses
($SHAPESHIFT_DATA or ../shared/data; skipped with a notice when absent), each operator
run, and what it made compared with the service's own answers."""
import os
import re
import shutil
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

import bpy
import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[2]
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(ROOT / "clients/python/src"))

import shapeshift_blender  # noqa: E402
from shapeshift_blender import meshes, work  # noqa: E402
from shapeshift_client import Client  # noqa: E402
from obj_mesh import mesh_object, read_obj  # noqa: E402

BIN = os.environ.get("SHAPESHIFT_BIN") or str(ROOT / "target/release/shapeshift")
DATA = Path(os.environ.get("SHAPESHIFT_DATA") or ROOT.parent / "shared/data") / "cat-poses"
POSES = ["cat-reference.obj", "cat-01.obj", "cat-02.obj"]


@pytest.fixture(scope="module")
def server():
    d = tempfile.mkdtemp(prefix="shapeshift-blender-")
    p = subprocess.Popen([BIN, "serve", "--addr", "127.0.0.1:0", "--no-demo", "--data-dir", f"{d}/data"],
                         stdout=subprocess.PIPE, stderr=open(f"{d}/log", "w"), text=True,
                         env={**os.environ, "SHAPESHIFT_TOKEN": ""})
    m = re.match(r"listening on (\S+)", p.stdout.readline())
    assert m, Path(d, "log").read_text()
    threading.Thread(target=p.stdout.read, daemon=True).start()
    yield m[1]
    p.terminate()
    p.wait(60)
    shutil.rmtree(d, ignore_errors=True)


@pytest.fixture
def scene(server):
    if not DATA.is_dir():
        print(f"NOTICE: Blender add-on tests skipped: no cat poses in {DATA}")
        pytest.skip(f"no cat poses in {DATA}")
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.context.preferences.system.use_online_access = False  # a local server needs none
    shapeshift_blender.register()
    s = bpy.context.scene.shapeshift
    s.url = server
    work.reports.clear()
    yield s
    shapeshift_blender.unregister()


def upload_objects(s):
    objs = [mesh_object(Path(p).stem, DATA / p) for p in POSES]
    for o in objs:
        o.select_set(True)
    bpy.context.view_layer.objects.active = objs[0]
    assert bpy.ops.shapeshift.upload() == {"FINISHED"}
    assert work.wait_all(120), "the upload did not finish"
    assert work.reports[-1][0] == "INFO", work.reports[-1]
    return objs


def last_report():
    return work.reports[-1] if work.reports else None


def test_upload_then_in_betweens_as_shape_keys_equal_the_services_frames(scene, server):
    objs = upload_objects(scene)
    assert scene.session and scene.poses == 3 and scene.target == objs[0].name
    scene.pose_from, scene.pose_to, scene.count, scene.refine = 1, 2, 3, 4
    assert bpy.ops.shapeshift.inbetweens() == {"FINISHED"}
    assert work.wait_all(120)
    assert last_report()[0] == "INFO", last_report()
    keys = objs[0].data.shape_keys.key_blocks
    names = [k.name for k in keys][1:]
    assert names == ["1→2 δ=0.25", "1→2 δ=0.5", "1→2 δ=0.75"], names
    direct = list(Client(server).frames(scene.session, 1, 2, deltas=[0.25, 0.5, 0.75], refine=4))
    for key, frame in zip(keys[1:], direct):
        got = meshes.coordinates(key.data)
        want = meshes.from_service(frame.positions).astype(np.float32)
        assert np.array_equal(got.astype(np.float32), want), f"{key.name}: off the service's f32 frame"


def test_shape_keys_as_poses_bake_an_animation(scene, server):
    base = mesh_object("cat", DATA / POSES[0])
    for p in POSES[1:]:
        vs, _ = read_obj(DATA / p)
        meshes.add_shape_key(base, Path(p).stem, meshes.from_service(vs))
    bpy.context.view_layer.objects.active = base
    scene.source = "SHAPE_KEYS"
    assert bpy.ops.shapeshift.upload() == {"FINISHED"}
    assert work.wait_all(120) and last_report()[0] == "INFO", last_report()
    scene.keys, scene.frames = "0,2,1", 9
    assert bpy.ops.shapeshift.bake() == {"FINISHED"}
    assert work.wait_all(120) and last_report()[0] == "INFO", last_report()
    baked = [k for k in base.data.shape_keys.key_blocks if k.name.startswith("shapeshift frame")]
    assert len(baked) == 9, len(baked)
    # Scene frame start + 4 is key 2 (the middle key) fully on: the evaluated mesh is pose 2.
    bpy.context.scene.frame_set(bpy.context.scene.frame_start + 4)
    dg = bpy.context.evaluated_depsgraph_get()
    ev = base.evaluated_get(dg).to_mesh()
    got = meshes.coordinates(ev.vertices)
    want = meshes.from_service(read_obj(DATA / POSES[2])[0])
    diag = np.linalg.norm(want.max(0) - want.min(0))
    assert np.abs(got - want).max() / diag < 1e-4


def test_the_rig_imports_and_evaluates_to_the_key_poses(scene, server):
    upload_objects(scene)
    scene.keys, scene.frames = "0,1,2", 25
    bpy.context.scene.render.fps = 24
    assert bpy.ops.shapeshift.import_rig() == {"FINISHED"}
    assert work.wait_all(120) and last_report()[0] == "INFO", last_report()
    arms = [o for o in bpy.data.objects if o.type == "ARMATURE"]
    assert len(arms) == 1
    skinned = [o for o in bpy.data.objects if o.type == "MESH" and any(m.type == "ARMATURE" for m in o.modifiers)]
    assert len(skinned) == 1
    rig = skinned[0]
    worst = 0.0
    for k, pose in enumerate(POSES):
        bpy.context.scene.frame_set(k * 12)  # key k at k · (25 − 1) / 24 / 2 s
        dg = bpy.context.evaluated_depsgraph_get()
        ev = rig.evaluated_get(dg)
        co = meshes.coordinates(ev.to_mesh().vertices)
        m = np.array(ev.matrix_world)
        co = co @ m[:3, :3].T + m[:3, 3]
        want = meshes.from_service(read_obj(DATA / pose)[0])
        diag = np.linalg.norm(want.max(0) - want.min(0))
        err = nearest_error(co, want) / diag
        worst = max(worst, err)
        assert err < 1e-4, f"rig at key {k}: {err:.2e} of the diagonal"
    print(f"rig through the add-on: worst {worst:.2e} of the diagonal")


def nearest_error(points, targets):
    worst = 0.0
    t2 = (targets ** 2).sum(1)
    for a in range(0, len(points), 1024):
        p = points[a:a + 1024]
        d2 = (p ** 2).sum(1)[:, None] - 2 * p @ targets.T + t2[None, :]
        worst = max(worst, float(np.sqrt(max(d2.min(1).max(), 0))))
    return worst


def test_parts_colour_the_mesh(scene, server):
    objs = upload_objects(scene)
    assert bpy.ops.shapeshift.show_parts() == {"FINISHED"}
    assert work.wait_all(60) and last_report()[0] == "INFO", last_report()
    attr = objs[0].data.color_attributes.get("shapeshift parts")
    assert attr is not None
    c = np.empty(len(attr.data) * 4)
    attr.data.foreach_get("color", c)
    parts = Client(scene.url).components(scene.session)["components"]
    assert len(np.unique(c.reshape(-1, 4).round(3), axis=0)) == parts


def test_an_unreachable_server_is_a_report_not_a_traceback(scene):
    for o in [mesh_object(Path(p).stem, DATA / p) for p in POSES[:2]]:
        o.select_set(True)
    scene.url = "http://127.0.0.1:9"  # discard: nothing listens
    assert bpy.ops.shapeshift.upload() == {"FINISHED"}
    assert work.wait_all(60)
    level, message = last_report()
    assert level == "ERROR" and "could not be reached" in message, message


def test_a_bad_upload_is_reported(scene, server):
    # Poses the service refuses: two meshes whose triangles all have no area.
    for name in ("flat-a", "flat-b"):
        mesh = bpy.data.meshes.new(name)
        mesh.from_pydata([(0, 0, 0), (1, 0, 0), (2, 0, 0), (3, 0, 0)], [], [(0, 1, 2), (1, 2, 3)])
        obj = bpy.data.objects.new(name, mesh)
        bpy.context.scene.collection.objects.link(obj)
        obj.select_set(True)
    assert bpy.ops.shapeshift.upload() == {"FINISHED"}
    assert work.wait_all(60)
    level, message = last_report()
    assert level == "ERROR" and message.startswith("upload: "), message
    print(f"a refused upload reports: {message}")
    # Meshes of different sizes are refused before anything is sent.
    with pytest.raises(RuntimeError, match="differ in vertex count"):
        bpy.ops.object.select_all(action="DESELECT")
        a = mesh_object("a", DATA / POSES[0])
        mesh = bpy.data.meshes.new("small")
        mesh.from_pydata([(0, 0, 0), (1, 0, 0), (0, 1, 0)], [], [(0, 1, 2)])
        b = bpy.data.objects.new("small", mesh)
        bpy.context.scene.collection.objects.link(b)
        a.select_set(True)
        b.select_set(True)
        bpy.context.view_layer.objects.active = a
        bpy.ops.shapeshift.upload()


def test_a_remote_server_needs_online_access(scene):
    scene.url = "http://192.0.2.1:8080"
    with pytest.raises(RuntimeError, match="online access is off"):
        bpy.ops.shapeshift.upload()


INSTALL = """
import sys, bpy, addon_utils
r = bpy.ops.extensions.package_install_files(filepath=sys.argv[1], repo="user_default", enable_on_install=True)
assert r == {"FINISHED"}, r
assert [a.module for a in bpy.context.preferences.addons if a.module.endswith(".shapeshift")], "not enabled"
assert bpy.ops.shapeshift.upload.idname() == "SHAPESHIFT_OT_upload"
import shapeshift_client
print("client from", shapeshift_client.__file__)
"""


def test_the_built_extension_installs_with_its_client(tmp_path):
    built = subprocess.run([sys.executable, str(HERE.parent / "build.py"), str(tmp_path / "dist")],
                           capture_output=True, text=True)
    assert built.returncode == 0, built.stderr
    zip_path = built.stdout.strip().splitlines()[-1]
    # A Blender of its own (user resources in a temporary folder), so nothing is
    # installed into the user's Blender.
    env = {**os.environ, "BLENDER_USER_RESOURCES": str(tmp_path / "user")}
    run = subprocess.run([sys.executable, "-c", INSTALL, zip_path], capture_output=True, text=True, env=env)
    assert run.returncode == 0, run.stdout + run.stderr
    assert str(tmp_path / "user") in run.stdout, run.stdout  # the client came from the wheel
