"""Between Blender meshes and the service: poses as OBJ (triangulated, in Blender's
vertex order, so frames come back in that order), frames as shape keys, a shape-key
animation, and the parts as a colour attribute."""
import numpy as np


def _triangles(mesh):
    """Each polygon fanned into triangles, and the polygon of each triangle (the
    service labels triangles)."""
    tris, owner = [], []
    for p in mesh.polygons:
        v = list(p.vertices)
        for k in range(1, len(v) - 1):
            tris.append((v[0], v[k], v[k + 1]))
            owner.append(p.index)
    return tris, owner


def coordinates(points):
    """An [V, 3] float array of `points` (mesh vertices or shape-key points)."""
    co = np.empty(len(points) * 3)
    points.foreach_get("co", co)
    return co.reshape(-1, 3)


def to_service(positions):
    """Blender's Z-up coordinates as glTF's Y-up ones (the service's glbs, and so its
    rig, are in those): (x, y, z) → (x, z, −y)."""
    p = np.asarray(positions, dtype=float)
    return np.stack([p[:, 0], p[:, 2], -p[:, 1]], axis=1)


def from_service(positions):
    """The service's (glTF) coordinates back in Blender's: (x, y, z) → (x, −z, y)."""
    p = np.asarray(positions)
    return np.stack([p[:, 0], -p[:, 2], p[:, 1]], axis=1)


def obj_bytes(mesh, positions):
    """One pose as OBJ: `positions` [V, 3] on `mesh`'s triangulated faces, in the
    service's axes."""
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in to_service(positions)]
    tris, _ = _triangles(mesh)
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in tris]
    return ("\n".join(lines) + "\n").encode()


def poses_of_objects(objects):
    """The poses of `objects` (one mesh each, the same vertex count), as (name, OBJ);
    the first object's faces serve for all."""
    counts = {o.name: len(o.data.vertices) for o in objects}
    if len(set(counts.values())) != 1:
        raise ValueError(f"the selected meshes differ in vertex count: {counts}")
    first = objects[0].data
    return [(f"{o.name}.obj", obj_bytes(first, coordinates(o.data.vertices))) for o in objects]


def poses_of_shape_keys(obj):
    """The poses of `obj`'s shape keys (the basis first), as (name, OBJ)."""
    keys = obj.data.shape_keys
    if keys is None or len(keys.key_blocks) < 2:
        raise ValueError(f"{obj.name} has fewer than two shape keys")
    return [(f"{k.name}.obj", obj_bytes(obj.data, coordinates(k.data))) for k in keys.key_blocks]


def add_shape_key(obj, name, positions):
    """A new shape key of `obj` at `positions` [V, 3] (object space), off."""
    if len(positions) != len(obj.data.vertices):
        raise ValueError(f"{name}: {len(positions)} positions for {len(obj.data.vertices)} vertices")
    if obj.data.shape_keys is None:
        obj.shape_key_add(name="Basis", from_mix=False)
    key = obj.shape_key_add(name=name, from_mix=False)
    key.data.foreach_set("co", np.asarray(positions, dtype=np.float32).ravel())
    key.value = 0.0  # added, not applied: the mesh looks as it did
    return key


def bake(obj, frames, start, name):
    """A shape-key animation: frame i of `frames` a shape key fully on at scene frame
    start + i and off at its neighbours' frames."""
    keys = [add_shape_key(obj, f"{name} {i}", p) for i, p in enumerate(frames)]
    for i, key in enumerate(keys):
        for f, value in ((start + i - 1, 0.0), (start + i, 1.0), (start + i + 1, 0.0)):
            key.value = value
            key.keyframe_insert("value", frame=f)
        key.value = 0.0
    return keys


def colour_parts(obj, labels, name="shapeshift parts"):
    """A face-corner colour attribute of `obj` with each polygon coloured by the part
    of its first triangle (`labels`: one per triangle of the uploaded faces)."""
    mesh = obj.data
    tris, owner = _triangles(mesh)
    if len(labels) != len(tris):
        raise ValueError(f"{len(labels)} part labels for {len(tris)} triangles")
    # Each polygon takes its first triangle's part (assigned last, so it wins).
    part = np.zeros(len(mesh.polygons), dtype=np.int64)
    part[np.asarray(owner)[::-1]] = np.asarray(labels)[::-1]
    palette = _palette(int(part.max()) + 1)
    attr = mesh.color_attributes.get(name) or mesh.color_attributes.new(name, "BYTE_COLOR", "CORNER")
    totals = np.empty(len(mesh.polygons), dtype=np.int64)
    mesh.polygons.foreach_get("loop_total", totals)
    colours = palette[np.repeat(part, totals)]  # loops are stored polygon by polygon
    attr.data.foreach_set("color", colours.ravel())
    mesh.color_attributes.active_color = attr
    return len(palette)


def _palette(n):
    """`n` distinct colours (golden-angle hues)."""
    import colorsys
    return np.array([(*colorsys.hsv_to_rgb((i * 0.618034) % 1.0, 0.65, 0.95), 1.0) for i in range(n)])
