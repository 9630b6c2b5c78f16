#!/usr/bin/env python3
"""Writes the project's own seed inputs for the fuzz targets into fuzz/corpus/TARGET/
(small files built here: OBJ text, glTF/glb with morph targets and a skin, HTTP
requests for every route). `run.sh` adds the shared meshes as seeds when they exist;
they are not committed."""
import json, os, struct, sys

root = os.path.dirname(os.path.abspath(__file__))

def put(target, name, data):
    d = os.path.join(root, "corpus", target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(data if isinstance(data, bytes) else data.encode())

QUAD = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\nf 1/1/1 2/1/1 3/1/1\nf 1//1 3//1 4//1\n"
TET = "# a tetrahedron\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 2 3 4\nf -4 -2 -1\ng x\nusemtl m\n"
POLY = "v 0 0 0\nv 2 0 0\nv 2 2 0\nv 0 2 0\nv 1 3 0\nf 1 2 3 5 4\n"

def glb(doc, bin_):
    js = json.dumps(doc).encode()
    js += b" " * (-len(js) % 4)
    bin_ += b"\0" * (-len(bin_) % 4)
    total = 12 + 8 + len(js) + 8 + len(bin_)
    return (struct.pack("<4sII", b"glTF", 2, total) + struct.pack("<I4s", len(js), b"JSON") + js
            + struct.pack("<I4s", len(bin_), b"BIN\0") + bin_)

def f32(v): return struct.pack("<%df" % len(v), *v)
def u16(v): return struct.pack("<%dH" % len(v), *v) + (b"\0\0" if len(v) % 2 else b"")

def morph_quad():
    pos = [0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0]
    idx = [0, 1, 2, 0, 2, 3]
    up = [0, 0, 1] * 4
    b = f32(pos) + u16(idx) + f32(up)
    doc = {
        "asset": {"version": "2.0"},
        "buffers": [{"byteLength": len(b)}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 48},
                        {"buffer": 0, "byteOffset": 48, "byteLength": 12},
                        {"buffer": 0, "byteOffset": 60, "byteLength": 48}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]},
                      {"bufferView": 1, "componentType": 5123, "count": 6, "type": "SCALAR"},
                      {"bufferView": 2, "componentType": 5126, "count": 4, "type": "VEC3", "min": [0, 0, 1], "max": [0, 0, 1]}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1, "targets": [{"POSITION": 2}, {"POSITION": 2}]}],
                    "extras": {"targetNames": ["up", "up again"]}}],
        "nodes": [{"mesh": 0, "translation": [0, 0, 1]}],
        "scenes": [{"nodes": [0]}],
    }
    return doc, b

def skinned_quad():
    doc, b = morph_quad()
    mesh = doc["meshes"][0]["primitives"][0]
    del mesh["targets"]
    off = len(b)
    joints = bytes([0, 0, 0, 0] * 2 + [1, 0, 0, 0] * 2)
    weights = f32([1, 0, 0, 0] * 4)
    ibm = f32([1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1] * 2)
    times = f32([0, 1])
    rots = f32([0, 0, 0, 1, 0, 0.7071, 0, 0.7071])
    b = b + joints + weights + ibm + times + rots
    views = doc["bufferViews"]
    for o, n in [(off, 16), (off + 16, 64), (off + 80, 128), (off + 208, 8), (off + 216, 32)]:
        views.append({"buffer": 0, "byteOffset": o, "byteLength": n})
    acc = doc["accessors"]
    acc += [{"bufferView": 3, "componentType": 5121, "count": 4, "type": "VEC4"},
            {"bufferView": 4, "componentType": 5126, "count": 4, "type": "VEC4"},
            {"bufferView": 5, "componentType": 5126, "count": 2, "type": "MAT4"},
            {"bufferView": 6, "componentType": 5126, "count": 2, "type": "SCALAR", "min": [0], "max": [1]},
            {"bufferView": 7, "componentType": 5126, "count": 2, "type": "VEC4"}]
    mesh["attributes"].update({"JOINTS_0": 3, "WEIGHTS_0": 4})
    doc["buffers"][0]["byteLength"] = len(b)
    doc["nodes"] = [{"mesh": 0, "skin": 0}, {"children": [2]}, {"translation": [1, 0, 0]}]
    doc["skins"] = [{"joints": [1, 2], "inverseBindMatrices": 5}]
    doc["animations"] = [{"samplers": [{"input": 6, "output": 7, "interpolation": "LINEAR"}],
                          "channels": [{"sampler": 0, "target": {"node": 2, "path": "rotation"}}]}]
    doc["scenes"] = [{"nodes": [0, 1]}]
    return doc, b

def gltf_embedded(doc, b):
    import base64
    doc = json.loads(json.dumps(doc))
    doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(b).decode()
    return json.dumps(doc).encode()

def main():
    for name, text in [("quad", QUAD), ("tet", TET), ("poly", POLY)]:
        put("import_obj", name + ".obj", text)
    m = morph_quad()
    s = skinned_quad()
    for pick in range(4):
        put("import_gltf", f"morph-{pick}.glb", bytes([pick]) + glb(*m))
        put("import_gltf", f"skin-{pick}.glb", bytes([pick]) + glb(*s))
        put("import_gltf", f"morph-{pick}.gltf", bytes([pick]) + gltf_embedded(*m))
    sess = "0123456789abcdef0123456789abcdef"
    mp = ("--fuzz\r\nContent-Disposition: form-data; name=\"pose\"; filename=\"a.obj\"\r\n\r\n" + TET
          + "\r\n--fuzz\r\nContent-Disposition: form-data; name=\"pose\"; filename=\"b.obj\"\r\n\r\n" + TET
          + "\r\n--fuzz\r\nContent-Disposition: form-data; name=\"levels\"\r\n\r\n2\r\n--fuzz--\r\n")
    job_mp = mp.replace("--fuzz--", "--fuzz\r\nContent-Disposition: form-data; name=\"job\"\r\n\r\n"
                        + '{"requests": [{"type": "frames", "from": 0, "to": 1, "count": 3}]}' + "\r\n--fuzz--")
    # [method: 0 GET, 1 POST, 2 DELETE][route][content type: 0 none, 1 json, 2 multipart, 3 glb, 4 gltf json]
    reqs = {
        "upload-multipart": (1, 0, 2, "", mp),
        "upload-glb": (1, 0, 3, "targets=0", glb(*m)),
        "upload-gltf": (1, 0, 4, "", gltf_embedded(*m)),
        "upload-skin": (1, 0, 3, "anim_times=0,0.5,1", glb(*s)),
        "session": (0, 1, 0, "", ""),
        "delete": (2, 1, 0, "", ""),
        "frames-count": (0, 2, 0, "from=0&to=1&count=3&format=ndjson", ""),
        "frames-deltas": (0, 2, 0, "from=1&to=2&deltas=0,0.5,1.5&method=gradient", ""),
        "frames-glb": (0, 2, 0, "from=0&to=2&count=2&format=glb", ""),
        "blend": (1, 3, 1, "", '{"weights": [[0.2, 0.3, 0.5], [1, 0, 0]], "format": "f32"}'),
        "animation": (1, 4, 1, "", '{"keys": [0, 1, 2, 0], "frames": 6, "fps": 30.0}'),
        "components": (0, 5, 0, "format=glb", ""),
        "job": (1, 6, 1, "", json.dumps({"session": sess, "requests": [
            {"type": "frames", "from": 0, "to": 1, "deltas": [0, 0.5]},
            {"type": "blend", "weights": [[1, 1, 1]]},
            {"type": "animation", "keys": [0, 1], "frames": 3}]})),
        "job-multipart": (1, 6, 2, "", job_mp),
        "job-inputs": (1, 6, 1, "", '{"inputs": {"urls": ["http://127.0.0.1:1/a.obj"]}, "requests": [{"type": "frames", "from": 0, "to": 1, "count": 2}]}'),
        "jobs": (0, 6, 0, "", ""),
        "job-get": (0, 7, 0, "", ""),
        "result": (0, 8, 0, "", ""),
        "health": (0, 9, 0, "", ""),
    }
    for name, (m_, r, c, q, body) in reqs.items():
        body = body if isinstance(body, bytes) else body.encode()
        put("http", name, bytes([m_, r, c]) + q.encode() + b"\n" + body)

if __name__ == "__main__":
    main()
