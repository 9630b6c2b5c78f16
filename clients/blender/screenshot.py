#!/usr/bin/env python3
"""The README's Blender picture, rendered by Blender itself (Workbench, headless):
`python screenshot.py URL CAT_POSES_DIR OUT.png` (a Python with `bpy`; a shapeshift
service at URL). Builds the cat's reference, pose 1 and pose 2 as objects, uploads
them through the add-on, adds the in-between of poses 1 → 2 at δ = ½ as a shape key
and colours the parts; renders pose 1, the in-between and pose 2 side by side."""
import math
import pathlib
import sys

import bpy

HERE = pathlib.Path(__file__).resolve().parent
sys.path[:0] = [str(HERE), str(HERE.parent / "python/src")]

import shapeshift_blender  # noqa: E402
from shapeshift_blender import meshes, work  # noqa: E402
from obj_mesh import mesh_object  # noqa: E402


def main(url, poses_dir, out):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    shapeshift_blender.register()
    s = bpy.context.scene.shapeshift
    s.url = url
    d = pathlib.Path(poses_dir)
    objs = [mesh_object(n, d / f"{n}.obj") for n in ("cat-reference", "cat-01", "cat-02")]
    for o in objs:
        o.select_set(True)
    bpy.context.view_layer.objects.active = objs[0]
    for op in (bpy.ops.shapeshift.upload, bpy.ops.shapeshift.show_parts):
        assert op() == {"FINISHED"}
        assert work.wait_all(120) and work.reports[-1][0] == "INFO", work.reports[-1]
    s.pose_from, s.pose_to, s.count = 1, 2, 1
    assert bpy.ops.shapeshift.inbetweens() == {"FINISHED"}
    assert work.wait_all(120) and work.reports[-1][0] == "INFO", work.reports[-1]
    ref = objs[0]
    ref.data.shape_keys.key_blocks["1→2 δ=0.5"].value = 1.0
    # Pose 1 on the left, pose 2 on the right: the reference object's own parts colours
    # copied onto them through the same mesh data.
    for o, name, dx in ((objs[1], "cat-01", -0.7), (objs[2], "cat-02", 0.7)):
        o.data = ref.data.copy()
        o.data.shape_keys.key_blocks["1→2 δ=0.5"].value = 0.0
        vs = meshes.coordinates(bpy.data.meshes[name].vertices)
        meshes.add_shape_key(o, "pose", vs).value = 1.0
        o.location.x = dx
    scene = bpy.context.scene
    scene.render.engine = "BLENDER_WORKBENCH"
    shading = scene.display.shading
    shading.color_type = "VERTEX"
    shading.light = "STUDIO"
    shading.show_cavity = True
    scene.render.resolution_x, scene.render.resolution_y = 1200, 480
    scene.render.film_transparent = False
    cam = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    scene.collection.objects.link(cam)
    cam.location = (0.0, -2.7, 0.5)
    cam.rotation_euler = (math.radians(84), 0, 0)
    cam.data.lens = 52
    scene.camera = cam
    scene.render.filepath = str(out)
    bpy.ops.render.render(write_still=True)
    print(f"wrote {out}: pose 1, the in-between at δ = 0.5 ({work.reports[-1][1]}), pose 2")


if __name__ == "__main__":
    main(*sys.argv[1:4])
