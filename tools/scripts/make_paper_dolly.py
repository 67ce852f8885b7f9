#!/usr/bin/env python3
"""Writes scenes/paper_dolly.glb: scenes/paper_scene.glb with an animation "dolly" of its camera.

Everything in the paper scene (meshes, materials, nodes, the camera and its still transform) is
copied unchanged; the script adds one animation, "dolly", of the camera node: 2 seconds, LINEAR
translation and rotation keys every 0.25 s that swing the camera along a gentle arc (ARC_DEG about
+Y, eased in and out) around the point the still camera looks at, always aimed at that point. That
point is where the still camera's view ray passes closest to the vertical axis through the centre of
the scene's world-space bounds (the POSITION accessors' min/max boxes through each node's world
transform); for the paper scene it is about (0.05, 0.32, -0.03), near the (0, 0.3, 0) of
scenes/README.md. Each key is the still camera turned about the vertical axis through that point:
its position turned about the axis, its rotation the turn's quaternion times the still rotation. So
the first key is the still camera (to float rounding), the camera keeps the still camera's (zero) roll, and the
loader's slerp between keys keeps it aimed. The output is deterministic: rerunning the script
rewrites the same bytes.

Usage: tools/scripts/make_paper_dolly.py [--input scenes/paper_scene.glb] [--output scenes/paper_dolly.glb]
Standard library only, with glb.py beside it (GLB reading and writing, node transforms).
"""
import argparse
import math
import os
import struct
import sys

from glb import (FLOAT, InputError, node_instances, normalize, pad, quat_columns, read_glb, scene_roots,
                 world_bounds, write_glb)

ANIMATION_NAME = "dolly"
DURATION_S = 2.0
KEY_COUNT = 9  # a key every 0.25 s: the linear chord between keys stays within 0.05% of the arc
ARC_DEG = 20.0  # how far the camera swings about the vertical axis through the aim point


def quat_mul(a, b):
    """The rotation b followed by a (Hamilton product a * b), both (x, y, z, w)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return [aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz]


def find_camera(doc, path):
    """The first perspective camera node of the default scene, as the renderer's loader picks it."""
    roots = scene_roots(doc)
    for node, _ in node_instances(doc):
        n = doc["nodes"][node]
        if "camera" in n and doc["cameras"][n["camera"]].get("type") == "perspective":
            # The animation replaces the node's local TRS, which is its world transform only at the root.
            if node not in roots or "matrix" in n:
                raise InputError(f"{path}: camera node {node} must be a root node given by translation and rotation")
            return node
    raise InputError(f"{path}: the default scene has no perspective camera node")


def aim_point(eye, forward, axis_x, axis_z):
    """Where the ray eye + s forward passes closest to the vertical line x = axis_x, z = axis_z."""
    fx, fz = forward[0], forward[2]
    horizontal = fx * fx + fz * fz
    if horizontal < 1e-12:
        raise InputError("the camera looks straight up or down; no aim point on a vertical axis")
    s = ((axis_x - eye[0]) * fx + (axis_z - eye[2]) * fz) / horizontal
    if s <= 0.0:
        raise InputError("the scene's centre is behind the camera")
    return [eye[k] + s * forward[k] for k in range(3)]


def smoothstep(u):
    return u * u * (3.0 - 2.0 * u)


def dolly_keys(eye, rotation, aim):
    """Times, translations and rotations: the still camera turned about the vertical axis through aim."""
    times, translations, rotations = [], [], []
    previous = None
    for k in range(KEY_COUNT):
        t = DURATION_S * k / (KEY_COUNT - 1)
        angle = math.radians(ARC_DEG) * smoothstep(t / DURATION_S)
        c, s = math.cos(angle), math.sin(angle)
        dx, dz = eye[0] - aim[0], eye[2] - aim[2]
        # Turning by `angle` about +Y: x' = x cos + z sin, z' = -x sin + z cos.
        translations.append([aim[0] + c * dx + s * dz, eye[1], aim[2] - s * dx + c * dz])
        turn = [0.0, math.sin(0.5 * angle), 0.0, math.cos(0.5 * angle)]
        q = normalize(quat_mul(turn, rotation))
        if previous is not None and sum(a * b for a, b in zip(q, previous)) < 0.0:
            q = [-x for x in q]  # the same rotation on the side of the previous key: a short slerp
        previous = q
        times.append(t)
        rotations.append(q)
    return times, translations, rotations


def add_animation(doc, bin_chunk, camera, times, translations, rotations):
    bin_chunk = pad(bin_chunk, b"\0")
    first_accessor = len(doc["accessors"])
    for data, type_, count, extra in [
        (struct.pack(f"<{len(times)}f", *times), "SCALAR", len(times),
         # glTF requires min and max on animation inputs: the float32 values stored.
         {"min": [struct.unpack("<f", struct.pack("<f", times[0]))[0]],
          "max": [struct.unpack("<f", struct.pack("<f", times[-1]))[0]]}),
        (b"".join(struct.pack("<3f", *p) for p in translations), "VEC3", len(translations), {}),
        (b"".join(struct.pack("<4f", *q) for q in rotations), "VEC4", len(rotations), {}),
    ]:
        doc["bufferViews"].append({"buffer": 0, "byteOffset": len(bin_chunk), "byteLength": len(data)})
        bin_chunk += pad(data, b"\0")
        accessor = {"bufferView": len(doc["bufferViews"]) - 1, "componentType": FLOAT, "count": count, "type": type_}
        accessor.update(extra)
        doc["accessors"].append(accessor)
    times_accessor = first_accessor
    doc.setdefault("animations", []).append({
        "name": ANIMATION_NAME,
        "samplers": [{"input": times_accessor, "output": first_accessor + 1, "interpolation": "LINEAR"},
                     {"input": times_accessor, "output": first_accessor + 2, "interpolation": "LINEAR"}],
        "channels": [{"sampler": 0, "target": {"node": camera, "path": "translation"}},
                     {"sampler": 1, "target": {"node": camera, "path": "rotation"}}]})
    doc["buffers"][0]["byteLength"] = len(bin_chunk)
    return bin_chunk


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    scenes = os.path.normpath(os.path.join(here, "..", "..", "scenes"))
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--input", default=os.path.join(scenes, "paper_scene.glb"))
    parser.add_argument("--output", default=os.path.join(scenes, "paper_dolly.glb"))
    args = parser.parse_args()
    try:
        doc, bin_chunk = read_glb(args.input)
        if doc.get("animations"):
            raise InputError(f"{args.input}: already has animations; expected the still paper scene")
        lo, hi = world_bounds(doc, args.input)
        camera = find_camera(doc, args.input)
        node = doc["nodes"][camera]
        eye = [float(x) for x in node.get("translation", [0.0, 0.0, 0.0])]
        rotation = normalize([float(x) for x in node.get("rotation", [0.0, 0.0, 0.0, 1.0])])
        forward = [-x for x in quat_columns(rotation)[2]]  # the camera looks down its -Z
        aim = aim_point(eye, forward, 0.5 * (lo[0] + hi[0]), 0.5 * (lo[2] + hi[2]))
        times, translations, rotations = dolly_keys(eye, rotation, aim)
        doc["asset"]["generator"] = "sgbounce tools/scripts/make_paper_dolly.py from paper_scene.glb"
        bin_chunk = add_animation(doc, bin_chunk, camera, times, translations, rotations)
        size = write_glb(args.output, doc, bin_chunk)
    except (OSError, InputError, ValueError, KeyError, IndexError) as e:
        print(f"make_paper_dolly: {e}", file=sys.stderr)
        return 2
    print(f"camera node {camera} at ({eye[0]:.4g}, {eye[1]:.4g}, {eye[2]:.4g}) "
          f"aims at ({aim[0]:.4g}, {aim[1]:.4g}, {aim[2]:.4g})")
    end = translations[-1]
    print(f"'{ANIMATION_NAME}': {KEY_COUNT} keys over {DURATION_S:g} s, {ARC_DEG:g} degrees about +Y, "
          f"ending at ({end[0]:.4g}, {end[1]:.4g}, {end[2]:.4g})")
    print(f"wrote {args.output} ({size} bytes)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
