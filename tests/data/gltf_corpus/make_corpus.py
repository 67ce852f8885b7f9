#!/usr/bin/env python3
"""Writes the malformed glTF corpus next to this script, and expected.json.

Every file here must make sgb::load_gltf throw an InputError whose message names the file and
contains the expected text (tests/unit/gltf_corpus_test.cpp checks both, also under ASan).
Most cases start from one valid triangle and break one thing. The files are committed; rerun this
script after changing it (python3, standard library only):

    python3 tests/data/gltf_corpus/make_corpus.py
"""
import base64
import copy
import json
import os
import struct

HERE = os.path.dirname(os.path.abspath(__file__))

POSITIONS = struct.pack("<9f", 0, 0, 0, 1, 0, 0, 0, 1, 0)
INDICES = struct.pack("<3H", 0, 1, 2) + b"\0\0"
BUFFER = POSITIONS + INDICES  # 44 bytes: positions at 0 (36 bytes), indices at 36 (6 bytes + 2 padding)


def data_uri(data):
    return "data:application/octet-stream;base64," + base64.b64encode(data).decode("ascii")


def triangle(buffer=BUFFER):
    """A valid glTF: one triangle, u16 indices, a data-URI buffer."""
    return {
        "asset": {"version": "2.0", "generator": "make_corpus.py"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"name": "tri", "primitives": [{"attributes": {"POSITION": 0}, "indices": 1, "material": 0}]}],
        "materials": [{"name": "grey", "pbrMetallicRoughness": {"baseColorFactor": [0.5, 0.5, 0.5, 1]}}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"},
            {"bufferView": 1, "componentType": 5123, "count": 3, "type": "SCALAR"},
        ],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 36},
            {"buffer": 0, "byteOffset": 36, "byteLength": 6},
        ],
        "buffers": [{"byteLength": len(buffer), "uri": data_uri(buffer)}],
    }


def glb(doc, bin_chunk, version=2):
    """A .glb with the JSON chunk padded with spaces and the BIN chunk with zeros."""
    text = json.dumps(doc).encode("utf-8")
    text += b" " * (-len(text) % 4)
    out = struct.pack("<II", len(text), 0x4E4F534A) + text
    if bin_chunk is not None:
        bin_chunk += b"\0" * (-len(bin_chunk) % 4)
        out += struct.pack("<II", len(bin_chunk), 0x004E4942) + bin_chunk
    return struct.pack("<4sII", b"glTF", version, 12 + len(out)) + out


def glb_triangle():
    doc = triangle()
    doc["buffers"] = [{"byteLength": len(BUFFER)}]
    return doc


CASES = {}  # file name -> (bytes, expected substring, limits or None)


def case(name, content, expected, limits=None):
    if isinstance(content, dict):
        content = json.dumps(content, indent=1).encode("utf-8")
    elif isinstance(content, str):
        content = content.encode("utf-8")
    assert name not in CASES, name
    CASES[name] = (content, expected, limits)


def modified(edit, buffer=BUFFER):
    doc = triangle(buffer)
    edit(doc)
    return doc


# --- ranges --------------------------------------------------------------------------------------
case("accessor_past_buffer_view.gltf",
     modified(lambda d: d["accessors"][0].update(byteOffset=24)),
     "accessor 0: byteOffset 24 + byteStride 12 x (count 3 - 1) + element size 12 = 60 exceeds bufferView 0 length 36")
case("buffer_view_past_buffer.gltf",
     modified(lambda d: d["bufferViews"][1].update(byteOffset=40)),
     "bufferView 1: byteOffset 40 + byteLength 6 = 46 exceeds buffer 0 length 44")
case("buffer_index_out_of_range.gltf",
     modified(lambda d: d["bufferViews"][0].update(buffer=3)),
     "bufferView 0: buffer 3 is out of range (the file has 1 buffer)")
case("stride_too_small.gltf",
     modified(lambda d: d["bufferViews"][0].update(byteStride=4)),
     "accessor 0: bufferView 0 byteStride 4 is smaller than the element size 12 (VEC3 of FLOAT)")
# 12 x (2^64 - 2) wraps around in 64-bit arithmetic: a naive check would pass it.
case("stride_overflow.gltf",
     modified(lambda d: d["accessors"][0].update(count=18446744073709551615)),
     "accessor 0: byteOffset 0 + byteStride 12 x (count 18446744073709551615 - 1) + element size 12 overflows 64-bit arithmetic")
case("stride_overflow_large_stride.gltf",
     modified(lambda d: (d["bufferViews"][0].update(byteStride=252), d["accessors"][0].update(count=1 << 62))),
     "accessor 0: byteOffset 0 + byteStride 252 x (count 4611686018427387904 - 1) + element size 12 overflows 64-bit arithmetic")

# --- indices -------------------------------------------------------------------------------------
case("index_past_vertex_count.gltf",
     triangle(POSITIONS + struct.pack("<3H", 0, 1, 7) + b"\0\0"),
     "mesh 'tri' (0) primitive 0: indices accessor 1 element 2 is 7, past the vertex count 3")
case("index_count_not_multiple_of_3.gltf",
     modified(lambda d: (d["accessors"][1].update(count=4), d["bufferViews"][1].update(byteLength=8)),
              POSITIONS + struct.pack("<4H", 0, 1, 2, 0)),
     "mesh 'tri' (0) primitive 0: indices accessor 1 has 4 elements, not a multiple of 3")
case("indices_wrong_type.gltf",
     modified(lambda d: d["accessors"][1].update(type="VEC3", count=1)),
     "mesh 'tri' (0) primitive 0: indices accessor 1 has type VEC3, expected SCALAR")
case("indices_float_component.gltf",
     modified(lambda d: (d["accessors"][1].update(componentType=5126, count=2), d["bufferViews"][1].update(byteLength=8))),
     "indices accessor 1 has componentType 5126 (FLOAT), expected UNSIGNED_BYTE, UNSIGNED_SHORT or UNSIGNED_INT")

# --- attributes ----------------------------------------------------------------------------------
case("nan_position.gltf",
     triangle(struct.pack("<9f", 0, 0, 0, 1, float("nan"), 0, 0, 1, 0) + INDICES),
     "mesh 'tri' (0) primitive 0: POSITION accessor 0 element 1 is (1, nan, 0), expected finite numbers")
case("inf_position.gltf",
     triangle(struct.pack("<9f", 0, 0, float("inf"), 1, 0, 0, 0, 1, 0) + INDICES),
     "POSITION accessor 0 element 0 is (0, 0, inf), expected finite numbers")
case("position_wrong_component_type.gltf",
     modified(lambda d: d["accessors"][0].update(componentType=5123)),
     "POSITION accessor 0 has componentType 5123 (UNSIGNED_SHORT), expected 5126 (FLOAT)")
case("position_wrong_type.gltf",
     modified(lambda d: d["accessors"][0].update(type="VEC2")),
     "POSITION accessor 0 has type VEC2, expected VEC3")
case("position_normalized.gltf",
     modified(lambda d: d["accessors"][0].update(normalized=True)),
     "POSITION accessor 0 is normalized, expected plain floats")
case("sparse_accessor.gltf",
     modified(lambda d: d["accessors"][0].update(sparse={
         "count": 1, "indices": {"bufferView": 1, "componentType": 5123}, "values": {"bufferView": 0}})),
     "POSITION accessor 0 is sparse; sparse accessors are not supported")
case("accessor_without_buffer_view.gltf",
     modified(lambda d: d["accessors"][0].pop("bufferView")),
     "POSITION accessor 0 has no bufferView")


def add_normals(d):
    d["accessors"].append({"bufferView": 2, "componentType": 5126, "count": 2, "type": "VEC3"})
    d["bufferViews"].append({"buffer": 0, "byteOffset": 0, "byteLength": 24})
    d["meshes"][0]["primitives"][0]["attributes"]["NORMAL"] = 2


case("normal_count_mismatch.gltf", modified(add_normals),
     "NORMAL accessor 2 has 2 elements, expected 3 (one per POSITION)")

# --- indices into arrays -------------------------------------------------------------------------
case("accessor_index_out_of_range.gltf",
     modified(lambda d: d["meshes"][0]["primitives"][0]["attributes"].update(POSITION=7)),
     "mesh 'tri' (0) primitive 0: attribute POSITION: accessor 7 is out of range (the file has 2 accessors)")
case("mesh_index_out_of_range.gltf",
     modified(lambda d: d["nodes"][0].update(mesh=4)),
     "node 0: mesh 4 is out of range (the file has 1 mesh)")
case("material_index_out_of_range.gltf",
     modified(lambda d: d["meshes"][0]["primitives"][0].update(material=2)),
     "mesh 'tri' (0) primitive 0: material 2 is out of range (the file has 1 material)")
case("node_index_out_of_range.gltf",
     modified(lambda d: d["scenes"][0].update(nodes=[0, 5])),
     "scene 0: node 5 is out of range (the file has 1 node)")
case("child_index_out_of_range.gltf",
     modified(lambda d: d["nodes"][0].update(children=[9])),
     "node 0: child node 9 is out of range (the file has 1 node)")
case("camera_index_out_of_range.gltf",
     modified(lambda d: d["nodes"][0].update(camera=3)),
     "node 0: camera 3 is out of range (the file has 0 cameras)")
case("scene_index_out_of_range.gltf",
     modified(lambda d: d.update(scene=4)),
     "the default 'scene' 4 is out of range (the file has 1 scene)")
case("primitive_mode_invalid.gltf",
     modified(lambda d: d["meshes"][0]["primitives"][0].update(mode=9)),
     "mesh 'tri' (0) primitive 0: mode 9 is not a glTF primitive mode")

# --- nodes ---------------------------------------------------------------------------------------
case("node_cycle.gltf",
     modified(lambda d: d.update(nodes=[{"mesh": 0, "children": [1]}, {"name": "back", "children": [0]}])),
     "node 0 is its own ancestor: the node hierarchy has a cycle (node 0 -> node 1 -> node 0)")
case("node_two_parents.gltf",
     modified(lambda d: (d.update(nodes=[{"children": [2]}, {"children": [2]}, {"mesh": 0}]),
                         d["scenes"][0].update(nodes=[0, 1]))),
     "node 2 is reached twice, from node 0 and from node 1 (a glTF node has at most one parent)")
case("node_depth_over_cap.gltf",
     modified(lambda d: d.update(nodes=[{"children": [i + 1]} for i in range(69)] + [{"mesh": 0}])),
     "node 64 is at depth 65 of the node hierarchy, over the limit of 64 (GltfLimits::max_node_depth)")
# JSON has no literal for infinity; 1e999 is the way a file says it, and the JSON parser refuses it.
case("inf_node_matrix.gltf",
     json.dumps(modified(lambda d: d["nodes"][0].update(matrix=[1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 12345, 0, 0, 1])), indent=1)
     .replace("12345", "1e999"),
     "number overflow parsing '1e999'")
# Finite matrices whose product is not.
case("node_matrix_overflow.gltf",
     modified(lambda d: d.update(nodes=[{"matrix": [1e200, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1], "children": [1]},
                                        {"matrix": [1e200, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1], "mesh": 0}])),
     "node 1: world transform is not finite")
case("position_overflows_float.gltf",
     modified(lambda d: d["nodes"][0].update(scale=[1e39, 1, 1])),
     "POSITION accessor 0 element 1 lands at (inf, 0, 0) in world space through node 0, outside float range")
case("matrix_not_affine.gltf",
     modified(lambda d: d["nodes"][0].update(matrix=[1, 0, 0, 0.5, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1])),
     "node 0: matrix bottom row is (0.5, 0, 0, 1), expected (0, 0, 0, 1)")
case("zero_quaternion.gltf",
     modified(lambda d: d["nodes"][0].update(rotation=[0, 0, 0, 0])),
     "node 0: rotation [0, 0, 0, 0] has length 0, expected a unit quaternion")

# --- external files ------------------------------------------------------------------------------
case("buffer_uri_escapes_folder.gltf",
     modified(lambda d: d["buffers"][0].update(uri="../outside.bin")),
     "external file '../outside.bin' leaves the asset's folder")
# tinygltf percent-decodes URIs before opening them.
case("buffer_uri_percent_escape.gltf",
     modified(lambda d: d["buffers"][0].update(uri="%2e%2e/%2e%2e/outside.bin")),
     "external file '../../outside.bin' leaves the asset's folder")
case("buffer_uri_absolute.gltf",
     modified(lambda d: d["buffers"][0].update(uri="/etc/hostname")),
     "external file '/etc/hostname' is an absolute path")
case("buffer_uri_scheme.gltf",
     modified(lambda d: d["buffers"][0].update(uri="file:///etc/hostname")),
     "external file 'file:///etc/hostname' has a URI scheme")
case("buffer_file_missing.gltf",
     modified(lambda d: d["buffers"][0].update(uri="missing.bin")),
     "external file 'missing.bin' does not exist in the asset's folder")
case("image_uri_directory.gltf",
     modified(lambda d: d.update(images=[{"uri": "image_dir"}])),
     "external file 'image_dir' is a folder, expected a file")
case("external_buffer_over_cap.gltf",
     modified(lambda d: d["buffers"][0].update(uri="big.bin", byteLength=4096)),
     "external file 'big.bin' is 4096 bytes, over the limit of 2048 bytes (GltfLimits::max_file_bytes)",
     {"max_file_bytes": 2048})

# --- containers and JSON -------------------------------------------------------------------------
case("empty.gltf", b"", "the file is empty (0 bytes)")
case("not_json.gltf", "hello, world\n", "not glTF: expected a JSON object ('{') or the .glb magic 'glTF' at byte 0, found 'h'")
case("truncated_json.gltf", '{"asset": {"version": "2.0"}, "nodes": [{"mesh": 0}',
     "unexpected end of input")
case("wrong_asset_version.gltf", modified(lambda d: d["asset"].update(version="1.0")),
     "asset.version is '1.0', expected 2.x")
case("required_extension_draco.gltf",
     modified(lambda d: d.update(extensionsUsed=["KHR_draco_mesh_compression"], extensionsRequired=["KHR_draco_mesh_compression"])),
     "requires the extension 'KHR_draco_mesh_compression', which this loader does not support")
# 100000 nested arrays in extras: tinygltf's recursive conversion would overflow the stack.
case("deep_nesting.gltf",
     json.dumps(triangle(), indent=1).replace('"generator"', '"extras": ' + "[" * 100000 + "]" * 100000 + ', "generator"', 1),
     "JSON nesting exceeds the limit of 64 levels at byte")
case("too_big.gltf", triangle(), "over the limit of 256 bytes (GltfLimits::max_file_bytes)", {"max_file_bytes": 256})
case("vertex_count_over_cap.gltf",
     modified(lambda d: (d.update(nodes=[{"children": [1, 2, 3, 4, 5, 6]}] + [{"mesh": 0, "translation": [i, 0, 0]} for i in range(6)]))),
     "brings the scene to 18 vertices after instancing, over the limit of 16 (GltfLimits::max_vertices)",
     {"max_vertices": 16})
case("triangle_count_over_cap.gltf",
     modified(lambda d: (d.update(nodes=[{"children": [1, 2, 3]}] + [{"mesh": 0, "translation": [i, 0, 0]} for i in range(3)]))),
     "brings the scene to 3 triangles after instancing, over the limit of 2 (GltfLimits::max_triangles)",
     {"max_triangles": 2})
def lines_only(d):
    primitive = d["meshes"][0]["primitives"][0]
    primitive["mode"] = 1
    del primitive["indices"]


case("no_triangles.gltf", modified(lines_only), "the scene has no triangles to render")
case("all_degenerate.gltf",
     triangle(POSITIONS + struct.pack("<3H", 0, 1, 1) + b"\0\0"),
     "the scene has no triangles to render")

# --- .glb ----------------------------------------------------------------------------------------
valid_glb = glb(glb_triangle(), BUFFER)
case("truncated.glb", valid_glb[: len(valid_glb) // 2],
     f"truncated .glb: the header says {len(valid_glb)} bytes, but the file has only {len(valid_glb) // 2}")
case("bad_magic.glb", b"GLTF" + valid_glb[4:],
     "not a binary glTF file: the first 4 bytes are 'GLTF' (47 4c 54 46), expected the magic 'glTF'")
json_length = struct.unpack_from("<I", valid_glb, 12)[0]
case("chunk_length_past_end.glb",
     valid_glb[:12] + struct.pack("<I", json_length + 400) + valid_glb[16:],
     f"chunk 0 (JSON) at byte 12 has length {json_length + 400}, past the end of the file")
# tinygltf 2.7.0 checks the BIN chunk without its 8-byte header: with a buffer as long as the chunk
# claims, it copies 4 bytes from past the end of the file.
lying_doc = glb_triangle()
lying_doc["buffers"][0]["byteLength"] = len(BUFFER) + 4
lying_glb = glb(lying_doc, BUFFER)
bin_offset = 20 + struct.unpack_from("<I", lying_glb, 12)[0]
case("bin_chunk_past_end.glb",
     lying_glb[:bin_offset] + struct.pack("<I", len(BUFFER) + 4) + lying_glb[bin_offset + 4:],
     f"chunk 1 (BIN) at byte {bin_offset} has length {len(BUFFER) + 4}, past the end of the file")
case("glb_version_1.glb", glb(glb_triangle(), BUFFER, version=1),
     "binary glTF version 1 is not supported (expected 2)")
case("glb_header_only.glb", struct.pack("<4sII", b"glTF", 2, 12),
     "the .glb has no chunks")
case("glb_short.glb", b"glTF\x02\x00", "truncated .glb: 6 bytes, but the header alone is 12 bytes")
deep_glb_doc = glb_triangle()
deep_glb_doc["asset"]["extras"] = json.loads("[" * 500 + "]" * 500)
case("glb_deep_nesting.glb", glb(deep_glb_doc, BUFFER), "JSON nesting exceeds the limit of 64 levels")
glb_buffer_past = glb_triangle()
glb_buffer_past["bufferViews"][1]["byteLength"] = 40
case("glb_buffer_view_past_bin.glb", glb(glb_buffer_past, BUFFER),
     "bufferView 1: byteOffset 36 + byteLength 40 = 76 exceeds buffer 0 length 44")


def main():
    for old in os.listdir(HERE):
        if old.endswith((".gltf", ".glb")):
            os.remove(os.path.join(HERE, old))
    expected = {}
    for name, (content, text, limits) in sorted(CASES.items()):
        with open(os.path.join(HERE, name), "wb") as f:
            f.write(content)
        expected[name] = {"error": text, "limits": limits} if limits else text
    # Helpers some cases point at: a folder given as an image, an external buffer over the cap.
    os.makedirs(os.path.join(HERE, "image_dir"), exist_ok=True)
    with open(os.path.join(HERE, "image_dir", "README.md"), "w") as f:
        f.write("A folder that image_uri_directory.gltf names as an image: the loader must refuse it.\n")
    with open(os.path.join(HERE, "big.bin"), "wb") as f:
        f.write(b"\0" * 4096)
    with open(os.path.join(HERE, "expected.json"), "w") as f:
        json.dump(expected, f, indent=2, sort_keys=True)
        f.write("\n")
    total = sum(os.path.getsize(os.path.join(HERE, n)) for n in os.listdir(HERE) if os.path.isfile(os.path.join(HERE, n)))
    print(f"{len(CASES)} cases, {total} bytes in {HERE}")


if __name__ == "__main__":
    main()
