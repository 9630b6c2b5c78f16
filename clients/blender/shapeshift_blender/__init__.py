"""shapeshift in Blender: a sidebar panel (3D view › shapeshift) that uploads poses —
the selected meshes, or the active mesh's shape keys — to a shapeshift service, and
brings back in-betweens as shape keys, a baked shape-key animation, the rig (armature
and skin, through Blender's glTF importer) and the parts as vertex colours.

HTTP runs on worker threads (`work`); a timer brings each result back to the main
thread and reports how it ended in Blender's report area. Poses go up in glTF's
Y-up axes (as the service's own glbs use them) and frames come back into Blender's."""
import os
import sys
import tempfile
import urllib.parse

import bpy
from bpy.props import EnumProperty, IntProperty, PointerProperty, StringProperty

from . import meshes, work

try:
    import shapeshift_client
except ImportError:  # a checkout: the client next to this add-on (clients/python)
    here = os.path.dirname(os.path.abspath(__file__))
    sys.path.append(os.path.join(here, "..", "..", "python", "src"))
    import shapeshift_client


def _online(url):
    """Whether Blender lets this add-on reach `url`: any host when online access is
    on, only this machine when it is off."""
    host = urllib.parse.urlparse(url).hostname or ""
    return bpy.app.online_access or host in ("127.0.0.1", "localhost", "::1")


class Settings(bpy.types.PropertyGroup):
    url: StringProperty(name="Server", default="http://127.0.0.1:8080")
    token: StringProperty(name="Token", subtype="PASSWORD", description="Bearer token, if the service asks for one")
    source: EnumProperty(
        name="Poses",
        items=[("OBJECTS", "Selected objects", "Each selected mesh is a pose (same vertex count); the active one first"),
               ("SHAPE_KEYS", "Shape keys", "The active mesh's shape keys are the poses, the basis first")],
    )
    session: StringProperty(name="Session", description="The session the poses were uploaded to")
    target: StringProperty(name="Object", description="The mesh that receives in-betweens and parts")
    poses: IntProperty(name="Poses", default=0, min=0)
    pose_from: IntProperty(name="From", default=0, min=0)
    pose_to: IntProperty(name="To", default=1, min=0)
    count: IntProperty(name="Count", default=3, min=1, max=1000, description="In-betweens, evenly spaced, ends excluded")
    deltas: StringProperty(name="δ", description="Explicit δ values, comma separated (instead of Count)")
    method: EnumProperty(name="Method", items=[("mms", "mms", "The paper's"), ("linear", "linear", ""), ("gradient", "gradient", "")])
    refine: IntProperty(name="Refine", default=0, min=0, max=64)
    keys: StringProperty(name="Keys", default="0,1", description="Key poses in order, comma separated")
    frames: IntProperty(name="Frames", default=24, min=2, max=2000, description="Frames over the whole animation")


def settings(context):
    return context.scene.shapeshift


def client(s):
    return shapeshift_client.Client(s.url, s.token or None, timeout=30.0, long_timeout=600.0)


def _keys(text):
    try:
        keys = [int(k) for k in text.replace(" ", "").split(",") if k != ""]
    except ValueError:
        raise ValueError(f"keys must be pose numbers separated by commas, not {text!r}") from None
    if len(keys) < 2:
        raise ValueError("at least two keys")
    return keys


def _target(s):
    obj = bpy.data.objects.get(s.target)
    if obj is None or obj.type != "MESH":
        raise ValueError(f"the object {s.target!r} that the poses came from is gone")
    return obj


def _session(s):
    """What a request over the uploaded poses needs, read on the main thread: the
    mesh they came from (by name: the worker never touches it), a client and the
    session."""
    return _target(s).name, client(s), s.session


class _Operator(bpy.types.Operator):
    """Checks shared by every operator; `begin(context, s)` starts the task."""

    needs_session = True

    def execute(self, context):
        s = settings(context)
        if not _online(s.url):
            self.report({"ERROR"}, "online access is off (Preferences › System › Network): only a server on this machine can be used")
            return {"CANCELLED"}
        if self.needs_session and not s.session:
            self.report({"ERROR"}, "upload poses first")
            return {"CANCELLED"}
        try:
            self.begin(context, s)
        except (ValueError, shapeshift_client.ShapeshiftError) as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        return {"FINISHED"}


class SHAPESHIFT_OT_upload(_Operator):
    """Upload the poses and find their near-rigid parts"""
    bl_idname = "shapeshift.upload"
    bl_label = "Upload poses"
    needs_session = False

    def begin(self, context, s):
        active = context.active_object
        if s.source == "SHAPE_KEYS":
            if active is None or active.type != "MESH":
                raise ValueError("no active mesh")
            poses, target = meshes.poses_of_shape_keys(active), active
        else:
            chosen = [o for o in context.selected_objects if o.type == "MESH"]
            if active in chosen:
                chosen.remove(active)
                chosen.insert(0, active)
            if len(chosen) < 2:
                raise ValueError("select at least two meshes (the poses)")
            poses, target = meshes.poses_of_objects(chosen), chosen[0]
        c = client(s)
        name = target.name

        def fetch():
            def seen(session):
                p = session.get("progress") or {}
                work.progress["upload"] = (p.get("stage", session["status"]), p.get("fraction"))
            return c.upload(poses, wait=True, progress=seen)

        def apply(session):
            s.session, s.target, s.poses = session["id"], name, len(poses)
            parts = session["stats"]["components"]
            return f"session {session['id'][:6]} ready: {len(poses)} poses, {parts} parts"

        work.start("upload", fetch, apply)


class SHAPESHIFT_OT_inbetweens(_Operator):
    """Add in-betweens of two poses as shape keys"""
    bl_idname = "shapeshift.inbetweens"
    bl_label = "Add in-betweens"

    def begin(self, context, s):
        name, c, sid = _session(s)
        a, b = s.pose_from, s.pose_to
        if s.deltas.strip():
            try:
                deltas = [float(d) for d in s.deltas.replace(" ", "").split(",") if d]
            except ValueError:
                raise ValueError(f"δ must be numbers separated by commas, not {s.deltas!r}") from None
        else:
            deltas = [(k + 1) / (s.count + 1) for k in range(s.count)]
        method, refine = s.method, s.refine

        def fetch():
            return list(c.frames(sid, a, b, deltas=deltas, method=method, refine=refine or None))

        def apply(frames):
            obj = bpy.data.objects[name]
            for f in frames:
                meshes.add_shape_key(obj, f"{a}→{b} δ={f.delta:g}", meshes.from_service(f.positions))
            return f"{len(frames)} in-betweens of poses {a} → {b} added to {name}"

        work.start("in-betweens", fetch, apply)


class SHAPESHIFT_OT_bake(_Operator):
    """Bake a keyframe animation through the key poses as shape-key animation"""
    bl_idname = "shapeshift.bake"
    bl_label = "Bake animation"

    def begin(self, context, s):
        name, c, sid = _session(s)
        keys = _keys(s.keys)
        # Frames per segment, ends included, so that the whole has about s.frames.
        per = max(2, round((s.frames - 1) / (len(keys) - 1)) + 1)
        method, refine, start = s.method, s.refine, context.scene.frame_start

        def fetch():
            return [f.positions for f in c.keyframes(sid, keys, per, method=method, refine=refine or None)]

        def apply(frames):
            obj = bpy.data.objects[name]
            meshes.bake(obj, [meshes.from_service(p) for p in frames], start, "shapeshift frame")
            bpy.context.scene.frame_end = start + len(frames) - 1
            return f"{len(frames)} frames over keys {keys} baked on {name}"

        work.start("bake", fetch, apply)


class SHAPESHIFT_OT_import_rig(_Operator):
    """Import the parts as an armature with a skin (the service's rig)"""
    bl_idname = "shapeshift.import_rig"
    bl_label = "Import rig"

    def begin(self, context, s):
        name, c, sid = _session(s)
        keys = _keys(s.keys)
        frames, place = s.frames, bpy.data.objects[name].matrix_world.copy()
        fps = context.scene.render.fps / context.scene.render.fps_base  # read here: no bpy off the main thread

        def fetch():
            return c.rig(sid, keys, frames, fps=fps)

        def apply(glb):
            fd, path = tempfile.mkstemp(suffix=".glb", prefix="shapeshift-rig-")
            with os.fdopen(fd, "wb") as f:
                f.write(glb)
            before = set(bpy.data.objects)
            try:
                bpy.ops.import_scene.gltf(filepath=path)
            finally:
                os.unlink(path)
            new = [o for o in bpy.data.objects if o not in before]
            for o in new:
                if o.parent is None:
                    o.matrix_world = place @ o.matrix_world
            arm = [o.name for o in new if o.type == "ARMATURE"]
            return f"rig imported: {', '.join(arm) or 'no armature'} over keys {keys}"

        work.start("rig", fetch, apply)


class SHAPESHIFT_OT_show_parts(_Operator):
    """Colour the mesh by its near-rigid parts"""
    bl_idname = "shapeshift.show_parts"
    bl_label = "Show parts"

    def begin(self, context, s):
        name, c, sid = _session(s)

        def fetch():
            return c.components(sid)

        def apply(parts):
            n = meshes.colour_parts(bpy.data.objects[name], parts["labels"])
            return f"{n} parts coloured on {name}"

        work.start("parts", fetch, apply)


class SHAPESHIFT_OT_report(bpy.types.Operator):
    """Puts a finished request's outcome into Blender's report area (the timer that
    finishes requests has no operator of its own to report through)"""
    bl_idname = "shapeshift.report"
    bl_label = "shapeshift report"
    bl_options = {"INTERNAL"}

    level: StringProperty(default="INFO")
    message: StringProperty()

    def execute(self, context):
        self.report({self.level}, self.message)
        return {"FINISHED"}


class SHAPESHIFT_PT_panel(bpy.types.Panel):
    bl_label = "shapeshift"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "shapeshift"

    def draw(self, context):
        s, col = settings(context), self.layout.column()
        col.prop(s, "url")
        col.prop(s, "token")
        col.prop(s, "source")
        col.operator("shapeshift.upload")
        for what, (stage, fraction) in ((w, p) for w, p in work.progress.items() if p):
            col.label(text=f"{what}: {stage}" + (f" {fraction:.0%}" if fraction is not None else ""))
        if s.session:
            col.label(text=f"session {s.session[:6]} · {s.poses} poses · {s.target}")
            box = col.box()
            row = box.row()
            row.prop(s, "pose_from")
            row.prop(s, "pose_to")
            box.prop(s, "count")
            box.prop(s, "deltas")
            box.prop(s, "method")
            box.prop(s, "refine")
            box.operator("shapeshift.inbetweens")
            box = col.box()
            box.prop(s, "keys")
            box.prop(s, "frames")
            box.operator("shapeshift.bake")
            box.operator("shapeshift.import_rig")
            col.operator("shapeshift.show_parts")
        if work.reports:
            level, message = work.reports[-1]
            col.label(text=message, icon="ERROR" if level == "ERROR" else "INFO")


classes = (Settings, SHAPESHIFT_OT_upload, SHAPESHIFT_OT_inbetweens, SHAPESHIFT_OT_bake,
           SHAPESHIFT_OT_import_rig, SHAPESHIFT_OT_show_parts, SHAPESHIFT_OT_report,
           SHAPESHIFT_PT_panel)


def register():
    for c in classes:
        bpy.utils.register_class(c)
    bpy.types.Scene.shapeshift = PointerProperty(type=Settings)


def unregister():
    del bpy.types.Scene.shapeshift
    for c in reversed(classes):
        bpy.utils.unregister_class(c)
