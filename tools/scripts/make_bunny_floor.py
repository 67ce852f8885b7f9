#!/usr/bin/env python3
"""Writes scenes/bunny_floor.glb: scenes/bunny_low.glb with a green floor under the bunny.

The bunny (its mesh, material and node) is copied unchanged; the script adds one square floor of
two triangles facing +Y, with normals and its own material (the paper scene's green floor: base
colour (0.1, 0.6, 0.1), roughness 0.9, metallic 0), so that indirect light from the floor reaches
the bunny. The floor sits just under the bunny's lowest point and is 4x the bunny's footprint wide,
centred under it; both come from the bunny's world-space bounds: the POSITION accessors' min/max
boxes taken through each node's world transform (the 8 corners of each box, so a rotated node gives
a conservative box). The output is deterministic: rerunning the script rewrites the same bytes.

Usage: tools/scripts/make_bunny_floor.py [--input scenes/bunny_low.glb] [--output scenes/bunny_floor.glb]
Standard library only, with glb.py beside it (GLB reading and writing, node transforms).
"""
import argparse
import os
import struct
import sys

from glb import FLOAT, InputError, pad, read_glb, world_bounds, write_glb

UNSIGNED_INT = 5125
ARRAY_BUFFER = 34962
ELEMENT_ARRAY_BUFFER = 34963
TRIANGLES = 4

FLOOR_BASE_COLOR = [0.1, 0.6, 0.1, 1.0]
FLOOR_ROUGHNESS = 0.9
FLOOR_METALLIC = 0.0
FLOOR_WIDTH_FACTOR = 4.0  # floor side / the bunny's larger horizontal extent
FLOOR_CELLS = 32  # grid cells per side (33 x 33 vertices): the bake works per vertex
# The floor lies this share of the bunny's height below its lowest point: close enough to read as
# contact, far enough that no bunny triangle at the lowest point is coplanar with the floor.
FLOOR_GAP_FACTOR = 1e-3


# --- transforms: 4x4 column-major lists, as glTF stores them -----------------------------------


def add_view(doc, bin_chunk, data, target):
    offset = len(bin_chunk)  # already a multiple of 4
    doc["bufferViews"].append({"buffer": 0, "byteOffset": offset, "byteLength": len(data), "target": target})
    return bin_chunk + pad(data, b"\0"), len(doc["bufferViews"]) - 1


def add_floor(doc, bin_chunk, lo, hi):
    height = hi[1] - lo[1]
    half = 0.5 * FLOOR_WIDTH_FACTOR * max(hi[0] - lo[0], hi[2] - lo[2])
    cx, cz = 0.5 * (lo[0] + hi[0]), 0.5 * (lo[2] + hi[2])
    y = lo[1] - FLOOR_GAP_FACTOR * height
    x0, x1, z0, z1 = cx - half, cx + half, cz - half, cz + half
    # A grid, not two triangles: the bake's visibility and distance maps live at the vertices, so a
    # floor of four corners would get neither the bunny's sky shadow nor any indirect light.
    n = FLOOR_CELLS
    positions = [(x0 + (x1 - x0) * i / n, y, z0 + (z1 - z0) * j / n) for j in range(n + 1) for i in range(n + 1)]
    indices = []
    for j in range(n):
        for i in range(n):
            a = j * (n + 1) + i
            # counter-clockwise seen from +Y (z grows with j, x with i): the front faces up
            indices += [a, a + n + 1, a + n + 2, a, a + n + 2, a + 1]

    bin_chunk = pad(bin_chunk, b"\0")
    pos_data = b"".join(struct.pack("<3f", *p) for p in positions)
    nrm_data = struct.pack("<3f", 0.0, 1.0, 0.0) * len(positions)
    idx_data = struct.pack(f"<{len(indices)}I", *indices)
    bin_chunk, pos_view = add_view(doc, bin_chunk, pos_data, ARRAY_BUFFER)
    bin_chunk, nrm_view = add_view(doc, bin_chunk, nrm_data, ARRAY_BUFFER)
    bin_chunk, idx_view = add_view(doc, bin_chunk, idx_data, ELEMENT_ARRAY_BUFFER)

    # min/max as the float32 values the file stores (the validator compares them exactly).
    stored = [struct.unpack("<3f", struct.pack("<3f", *p)) for p in positions]
    accessors = doc["accessors"]
    accessors.append({"bufferView": pos_view, "componentType": FLOAT, "count": len(positions), "type": "VEC3",
                      "min": [min(p[k] for p in stored) for k in range(3)],
                      "max": [max(p[k] for p in stored) for k in range(3)]})
    accessors.append({"bufferView": nrm_view, "componentType": FLOAT, "count": len(positions), "type": "VEC3"})
    accessors.append({"bufferView": idx_view, "componentType": UNSIGNED_INT, "count": len(indices), "type": "SCALAR",
                      "min": [0], "max": [len(positions) - 1]})
    first = len(accessors) - 3

    doc.setdefault("materials", []).append({
        "name": "floor_green",
        "pbrMetallicRoughness": {"baseColorFactor": FLOOR_BASE_COLOR, "metallicFactor": FLOOR_METALLIC,
                                 "roughnessFactor": FLOOR_ROUGHNESS},
        "alphaMode": "OPAQUE", "doubleSided": False})
    doc["meshes"].append({"name": "floor", "primitives": [{
        "attributes": {"POSITION": first, "NORMAL": first + 1}, "indices": first + 2, "mode": TRIANGLES,
        "material": len(doc["materials"]) - 1}]})
    doc["nodes"].append({"name": "floor", "mesh": len(doc["meshes"]) - 1})
    floor_node = len(doc["nodes"]) - 1
    if doc.get("scenes"):
        doc["scenes"][doc.get("scene", 0)].setdefault("nodes", []).append(floor_node)
    doc["buffers"][0]["byteLength"] = len(bin_chunk)
    return bin_chunk, (x0, x1, y, z0, z1)


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    scenes = os.path.normpath(os.path.join(here, "..", "..", "scenes"))
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--input", default=os.path.join(scenes, "bunny_low.glb"))
    parser.add_argument("--output", default=os.path.join(scenes, "bunny_floor.glb"))
    args = parser.parse_args()
    try:
        doc, bin_chunk = read_glb(args.input)
        lo, hi = world_bounds(doc, args.input)
        doc["asset"]["generator"] = "sgbounce tools/scripts/make_bunny_floor.py from bunny_low.glb"
        bin_chunk, (x0, x1, y, z0, z1) = add_floor(doc, bin_chunk, lo, hi)
        size = write_glb(args.output, doc, bin_chunk)
    except (OSError, InputError, ValueError, KeyError, IndexError) as e:
        print(f"make_bunny_floor: {e}", file=sys.stderr)
        return 2
    print(f"bunny bounds ({lo[0]:.4g}, {lo[1]:.4g}, {lo[2]:.4g}) - ({hi[0]:.4g}, {hi[1]:.4g}, {hi[2]:.4g})")
    print(f"floor y = {y:.6g}, x in [{x0:.4g}, {x1:.4g}], z in [{z0:.4g}, {z1:.4g}]")
    print(f"wrote {args.output} ({size} bytes)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
