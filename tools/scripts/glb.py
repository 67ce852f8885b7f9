"""GLB (binary glTF 2.0) reading and writing, and the node transforms, for the scene scripts.

Shared by make_bunny_floor.py and make_paper_dolly.py (which import it from their own folder).
Standard library only. Matrices are 4x4 column-major lists, as glTF stores them; quaternions are
(x, y, z, w).
"""
import json
import math
import os
import struct

GLB_MAGIC = b"glTF"
CHUNK_JSON = 0x4E4F534A
CHUNK_BIN = 0x004E4942
FLOAT = 5126

IDENTITY = [1.0, 0, 0, 0, 0, 1.0, 0, 0, 0, 0, 1.0, 0, 0, 0, 0, 1.0]


class InputError(Exception):
    pass


def read_glb(path):
    with open(path, "rb") as f:
        data = f.read()
    if len(data) < 12:
        raise InputError(f"{path}: {len(data)} bytes, too short for a GLB header (12 bytes)")
    magic, version, length = struct.unpack_from("<4sII", data, 0)
    if magic != GLB_MAGIC or version != 2:
        raise InputError(f"{path}: not a glTF 2.0 binary (magic {magic!r}, version {version})")
    if length != len(data):
        raise InputError(f"{path}: header says {length} bytes, the file has {len(data)}")
    doc, bin_chunk, offset = None, b"", 12
    while offset < len(data):
        if offset + 8 > len(data):
            raise InputError(f"{path}: truncated chunk header at byte {offset}")
        chunk_length, chunk_type = struct.unpack_from("<II", data, offset)
        body = data[offset + 8 : offset + 8 + chunk_length]
        if len(body) != chunk_length:
            raise InputError(f"{path}: chunk at byte {offset} claims {chunk_length} bytes, {len(body)} remain")
        if chunk_type == CHUNK_JSON and doc is None:
            doc = json.loads(body.decode("utf-8"))
        elif chunk_type == CHUNK_BIN and not bin_chunk:
            bin_chunk = body
        offset += 8 + chunk_length
    if doc is None:
        raise InputError(f"{path}: no JSON chunk")
    if len(doc.get("buffers", [])) != 1 or "uri" in doc["buffers"][0]:
        raise InputError(f"{path}: expected exactly one buffer, the GLB's BIN chunk")
    return doc, bin_chunk


def pad(data, byte):
    return data + byte * (-len(data) % 4)


def write_glb(path, doc, bin_chunk):
    text = pad(json.dumps(doc, separators=(",", ":")).encode("utf-8"), b" ")
    binary = pad(bin_chunk, b"\0")
    length = 12 + 8 + len(text) + 8 + len(binary)
    out = struct.pack("<4sII", GLB_MAGIC, 2, length)
    out += struct.pack("<II", len(text), CHUNK_JSON) + text
    out += struct.pack("<II", len(binary), CHUNK_BIN) + binary
    tmp = path + ".tmp"
    with open(tmp, "wb") as f:
        f.write(out)
    os.replace(tmp, path)
    return length


def mat_mul(a, b):
    return [sum(a[k * 4 + r] * b[c * 4 + k] for k in range(4)) for c in range(4) for r in range(4)]


def normalize(v):
    n = math.sqrt(sum(x * x for x in v)) or 1.0
    return [x / n for x in v]


def quat_columns(q):
    """The columns of the rotation matrix of the unit quaternion q = (x, y, z, w)."""
    x, y, z, w = normalize(q)
    return [
        [1 - 2 * (y * y + z * z), 2 * (x * y + z * w), 2 * (x * z - y * w)],
        [2 * (x * y - z * w), 1 - 2 * (x * x + z * z), 2 * (y * z + x * w)],
        [2 * (x * z + y * w), 2 * (y * z - x * w), 1 - 2 * (x * x + y * y)],
    ]


def local_transform(node):
    if "matrix" in node:
        return [float(x) for x in node["matrix"]]
    tx, ty, tz = node.get("translation", [0.0, 0.0, 0.0])
    rot = quat_columns(node.get("rotation", [0.0, 0.0, 0.0, 1.0]))
    s = node.get("scale", [1.0, 1.0, 1.0])
    m = []
    for c in range(3):
        m += [rot[c][0] * s[c], rot[c][1] * s[c], rot[c][2] * s[c], 0.0]
    return m + [tx, ty, tz, 1.0]


def transform_point(m, p):
    return [m[r] * p[0] + m[4 + r] * p[1] + m[8 + r] * p[2] + m[12 + r] for r in range(3)]


def scene_roots(doc):
    nodes = doc.get("nodes", [])
    if "scenes" in doc and doc["scenes"]:
        return doc["scenes"][doc.get("scene", 0)].get("nodes", [])
    children = {c for n in nodes for c in n.get("children", [])}
    return [i for i in range(len(nodes)) if i not in children]



def node_instances(doc):
    """(node index, world matrix) for every node of the default scene, depth first in order."""
    nodes = doc.get("nodes", [])
    out, stack = [], [(i, IDENTITY) for i in reversed(scene_roots(doc))]
    while stack:
        i, parent = stack.pop()
        world = mat_mul(parent, local_transform(nodes[i]))
        out.append((i, world))
        stack += [(c, world) for c in reversed(nodes[i].get("children", []))]
    return out



def world_bounds(doc, path):
    lo, hi = [math.inf] * 3, [-math.inf] * 3
    for node, world in node_instances(doc):
        if "mesh" not in doc["nodes"][node]:
            continue
        mesh = doc["nodes"][node]["mesh"]
        for prim_index, prim in enumerate(doc["meshes"][mesh]["primitives"]):
            accessor = doc["accessors"][prim["attributes"]["POSITION"]]
            if "min" not in accessor or "max" not in accessor:
                raise InputError(f"{path}: mesh {mesh} primitive {prim_index}: POSITION accessor has no min/max")
            a, b = accessor["min"], accessor["max"]
            for corner in range(8):
                p = [b[k] if corner >> k & 1 else a[k] for k in range(3)]
                w = transform_point(world, p)
                lo = [min(lo[k], w[k]) for k in range(3)]
                hi = [max(hi[k], w[k]) for k in range(3)]
    if lo[0] == math.inf:
        raise InputError(f"{path}: the default scene has no mesh")
    return lo, hi
