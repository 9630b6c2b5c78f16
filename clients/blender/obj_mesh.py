"""An OBJ pose as a Blender mesh, for the add-on's tests and the README's picture
(the add-on itself takes meshes from the scene): its vertices in the file's order, its
Y-up axes turned into Blender's Z-up ones."""
import numpy as np

import bpy
from shapeshift_blender import meshes


def read_obj(path):
    """An OBJ's vertex positions [V, 3] and faces (0-based)."""
    vs, fs = [], []
    for line in open(path):
        if line.startswith("v "):
            vs.append([float(x) for x in line.split()[1:4]])
        elif line.startswith("f "):
            fs.append([int(t.split("/")[0]) - 1 for t in line.split()[1:]])
    return np.array(vs), fs


def mesh_object(name, path):
    """A new object `name` in the scene, the mesh of the OBJ at `path`."""
    vs, fs = read_obj(path)
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(meshes.from_service(vs).tolist(), [], fs)
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    return obj
