"""Our glbs in Blender (issue 38): each imports with Blender's own glTF importer without a
warning or an error in its report, and evaluated in Blender (depsgraph, at each key
time of an animation or a rig) its vertices are the service's frames within 1e-4 of
the bounding-box diagonal. Morph targets arrive as shape keys named by
`extras.targetNames`; the textured asset keeps its material, image and UV map."""
import bpy
import numpy as np
import pytest

from conftest import (BLEND_FRAME, FRAMES, POSES, RIG_FRAMES, RIG_KEYS, diagonal, evaluated, glb_json,
                      with_json,
                      nearest, read_obj, rest)

TOLERANCE = 1e-4  # of the bounding-box diagonal


def mesh_objects():
    return [o for o in bpy.data.objects if o.type == "MESH"]


def the_character():
    """The one mesh of an output made from OBJ-like poses (the textured asset has a
    ground plane too: the character is the larger)."""
    return max(mesh_objects(), key=lambda o: len(o.data.vertices))


def vertex_map(points, expected, what):
    """Each Blender vertex's vertex of `expected`, matched where they coincide (a glTF
    vertex is a welded vertex, or one of its copies along a UV seam)."""
    idx, dist = nearest(points, expected)
    diag = diagonal(expected)
    assert dist.max() <= 1e-5 * diag, f"{what}: a vertex {dist.max() / diag:.2e} of the diagonal from any expected one"
    _, back = nearest(expected, points)
    assert back.max() <= 1e-5 * diag, f"{what}: an expected vertex {back.max() / diag:.2e} of the diagonal from any Blender one"
    return idx


def assert_equal(points, expected, idx, what):
    err = np.linalg.norm(points - expected[idx], axis=1).max() / diagonal(expected)
    assert err <= TOLERANCE, f"{what}: {err:.2e} of the diagonal from the service's frame"
    return err


def assert_plays(obj, frames_dir, what):
    """The animated `obj` at Blender frame k is frame k of `frames_dir` (frame k is at
    time k / fps, and the importer keeps the scene at the animation's fps): the worst
    distance over the frames, as a fraction of the diagonal."""
    idx, worst = None, 0.0
    for k in range(FRAMES):
        points, expected = evaluated(obj, k), read_obj(frames_dir / f"frame-{k:04}.obj")
        if idx is None:  # matched on the first frame, held on the others
            idx = vertex_map(points, expected, f"{what} at frame 0")
        worst = max(worst, assert_equal(points, expected, idx, f"{what} frame {k}"))
    return worst


def shape_key_names(obj):
    keys = obj.data.shape_keys
    return [k.name for k in keys.key_blocks][1:] if keys else []


def target_names(path):
    """`extras.targetNames` of each mesh of a glb that has morph targets."""
    meshes = glb_json(path)["meshes"]
    return [m["extras"]["targetNames"] for m in meshes if "targetNames" in m.get("extras", {})]


def test_frame_glbs_import_cleanly_and_are_the_frames(outputs, blender):
    worst = 0.0
    for k in range(FRAMES):
        bpy.ops.wm.read_factory_settings(use_empty=True)
        path = outputs / f"frames-glb/frame-{k:04}.glb"
        assert blender.load(path) == [], path
        obj = the_character()
        expected = read_obj(outputs / f"frames-obj/frame-{k:04}.obj")
        points = evaluated(obj)
        idx = vertex_map(points, expected, path.name)
        worst = max(worst, assert_equal(points, expected, idx, path.name))
    print(f"frames glb: worst {worst:.2e} of the diagonal over {FRAMES} frames")


def test_the_animation_plays_the_frames_at_their_times(outputs, blender):
    path = outputs / "animation.glb"
    assert blender.load(path) == []
    obj = the_character()
    assert shape_key_names(obj) == target_names(path)[0]
    worst = assert_plays(obj, outputs / "frames-obj", "animation")
    print(f"animation: worst {worst:.2e} of the diagonal over {FRAMES} frames")


def test_a_blend_is_the_blended_frame(outputs, blender):
    path = outputs / "blend.glb"
    assert blender.load(path) == []
    expected = read_obj(outputs / f"frames-obj/frame-{BLEND_FRAME:04}.obj")
    points = evaluated(the_character())
    err = assert_equal(points, expected, vertex_map(points, expected, "blend"), "blend")
    print(f"blend: {err:.2e} of the diagonal")


def test_the_components_arrive_coloured_on_the_reference_pose(outputs, blender):
    path = outputs / "components.glb"
    assert blender.load(path) == []
    obj = the_character()
    assert len(obj.data.color_attributes) >= 1, "no colour attribute"
    colours = obj.data.color_attributes[0]
    values = np.empty(len(colours.data) * 4)
    colours.data.foreach_get("color", values)
    distinct = len(np.unique(values.reshape(-1, 4).round(3), axis=0))
    parts = glb_json(path)
    assert distinct >= 2, f"{distinct} colour(s): the parts are not told apart"
    expected = read_obj(outputs / "pose-0/frame-0000.obj")
    points = rest(obj)
    assert_equal(points, expected, vertex_map(points, expected, "components"), "components")
    print(f"components: {distinct} colours, {len(parts['meshes'])} mesh(es)")


def test_the_rig_evaluates_to_its_key_poses(outputs, blender):
    path = outputs / "rig.glb"
    assert blender.load(path) == []
    arm = [o for o in bpy.data.objects if o.type == "ARMATURE"]
    assert len(arm) == 1, f"{len(arm)} armatures"
    obj = the_character()
    assert any(m.type == "ARMATURE" for m in obj.modifiers), "the mesh is not skinned"
    assert shape_key_names(obj) == target_names(path)[0]
    first = read_obj(outputs / f"pose-{RIG_KEYS[0]}/frame-0000.obj")
    idx = vertex_map(evaluated(obj, 0), first, "rig at its first key")
    worst = 0.0
    for k, pose in enumerate(RIG_KEYS):
        # Key k is at time k · (frames − 1) / fps / (keys − 1): frame k · 24 / 2 here.
        frame = k * (RIG_FRAMES - 1) // (len(RIG_KEYS) - 1)
        expected = read_obj(outputs / f"pose-{pose}/frame-0000.obj")
        worst = max(worst, assert_equal(evaluated(obj, frame), expected, idx, f"rig key {k} (pose {pose})"))
    print(f"rig: worst {worst:.2e} of the diagonal at {len(RIG_KEYS)} keys")


def test_the_textured_asset_keeps_its_material_image_and_uvs(outputs, blender):
    path = outputs / "textured-animation.glb"
    assert blender.load(path) == []
    assert len(mesh_objects()) == 2, [o.name for o in mesh_objects()]
    obj = the_character()
    assert obj.data.uv_layers, "no UV map"
    materials = [m for m in obj.data.materials if m]
    assert materials, "no material"
    images = [n.image for m in materials if m.node_tree for n in m.node_tree.nodes
              if n.type == "TEX_IMAGE" and n.image]
    assert images and all(i.size[0] > 0 for i in images), "no texture image"
    assert shape_key_names(obj) == target_names(path)[0]
    worst = assert_plays(obj, outputs / "textured-obj", "textured")
    print(f"textured: {len(materials)} material(s), images {[i.name for i in images]}, worst {worst:.2e}")


@pytest.mark.parametrize("pose", range(len(POSES)))
def test_the_poses_written_by_demo_import_cleanly(outputs, blender, pose):
    path = outputs / f"demo/{POSES[pose]}"
    assert blender.load(path) == []
    expected = read_obj(outputs / f"pose-{pose}/frame-0000.obj")
    points = evaluated(the_character())
    assert_equal(points, expected, vertex_map(points, expected, path.name), path.name)


def test_the_importers_report_is_read(outputs, blender, tmp_path):
    # The checks above are only as good as their reading of the report: an asset whose
    # image is missing gets an error in it, and so does one that requires an
    # extension Blender lacks (which ends the import).
    def lose_image(doc):
        doc["images"][0] = {"uri": "missing.png"}

    def require_unknown(doc):
        doc["extensionsUsed"] = doc["extensionsRequired"] = ["EXT_not_a_real_one"]

    for name, edit in (("image", lose_image), ("extension", require_unknown)):
        bad = with_json(outputs / "textured-animation.glb", tmp_path / f"{name}.glb", edit)
        bpy.ops.wm.read_factory_settings(use_empty=True)
        reports = blender.load(bad)
        assert reports, f"nothing reported on a glb with a broken {name}"
        print(f"reported ({name}): {reports[0]}")
