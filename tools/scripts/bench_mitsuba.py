#!/usr/bin/env python3
"""The peer benchmark: Mitsuba 3 on the same CPU cores, its time-vs-error curve against our truth.

Renders a scene manifest (scenes/*.json) with Mitsuba 3 (llvm_ad_rgb variant, Dr.Jit's LLVM backend
on the host's cores) exactly as our reference tracer defines the image (engine/reference/), and
measures, for each sample count, the warm render time and the relMSE against a converged,
box-filtered truth written by `reference --jitter`; a second curve adds Intel Open Image Denoise
(pyoidn, RT filter, HDR, albedo and normal guides). Not a dependency of the renderer: set up with
tools/scripts/setup_peer_bench.sh, run with .venv-peer/bin/python.

What is matched, and how (each checked: --check-bsdf and the converged comparison):
  geometry  every TRIANGLES primitive of every node of the default scene, in world space through the
            node transforms, normals through the cofactor matrix, the winding swapped under a mirror,
            zero-area triangles dropped, missing normals computed smooth and area-weighted
            (engine/scene/gltf_loader.cpp), one mi.Mesh per primitive;
  materials the glTF 2.0 reference BRDF (METHOD.md section 5) as engine/reference/brdf.cpp evaluates
            and samples it, as a Python BSDF (GltfReferenceBsdf): two-sided as our tracer (normals
            turned toward the viewer; the geometric normal where the shading normal faces away),
            no light from below the geometric normal;
  light     the environment as `envmap` with the same lookup (u = frac(atan2(x, -z) / 2 pi),
            v = acos(y) / pi, bilinear, u wrapping, v clamped at the texel centres): Mitsuba's
            bilinear grid has its rows at v = j / (H - 1), ours at (j + 0.5) / H, so the map is
            handed over resampled to 2H + 1 rows (ours at the odd rows, the midpoints between),
            on which Mitsuba's bilinear lookup is ours exactly; rotation_deg about +Y as to_world,
            intensity as scale;
  camera    the manifest's camera keys over the glTF camera (else framed from the bounds), a
            perspective sensor with fov_axis y, a box pixel filter (our --jitter truth);
  paths     `path`, max_depth 3 = direct + one bounce (our "combined"), 2 for "direct"; the
            environment seen directly counts (hide_emitters false). Russian roulette starts at depth
            5 (rr_depth): never, at these depths.

Error: relMSE = mean((x - y)^2 / (y^2 + 0.01)) over R, G, B, on all pixels and on the surfaces
(the truth's coverage > 0.5, as compare_images(a, b, &coverage) in engine/image/metrics.cpp).
Time: wall clock around mi.render and the copy of its result to the host (which waits for the
kernels), warm (an untimed render at each sample count first), min and median of --repeats runs
that go round the sample counts; on a shared machine each waits for the other processes to be
idle (and is done again when they took more than --max-foreign of the CPUs meanwhile). The OIDN
curve's time is the path render + the guides' render (the `aov` integrator: albedo, shading
normal; the same spp and seed) + the denoise.

Usage: bench_mitsuba.py --scene scenes/paper.json --truth TRUTH.exr [--width 128 --height 128]
         [--spp 1,2,4,...,256] [--out out/mitsuba] [--repeats 3] [--mode combined|direct]
         [--converged-spp 1024 --converged-renders 2] [--check-bsdf] [--no-oidn] [--threads N]
         [--max-foreign 0.1 --quiet-wait-total 900]
Writes OUT/mitsuba.csv, OUT/summary.md, OUT/summary.json and OUT/mitsuba-<spp>spp[-oidn].exr
(the last repeat's image).
"""
import os

os.environ.setdefault("DRJIT_LIBLLVM_PATH", "/usr/lib/x86_64-linux-gnu/libLLVM-19.so")

import argparse
import importlib.metadata
import json
import math
import platform
import statistics
import subprocess
import sys
import time

sys.dont_write_bytecode = True  # no __pycache__ beside the scripts
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import glb  # noqa: E402  (tools/scripts/glb.py: GLB reading, node transforms)

try:
    import drjit as dr
    import mitsuba as mi
    import numpy as np
except ImportError:
    # Run by another Python (python3 tools/scripts/bench_mitsuba.py): hand over to the venv's.
    venv = os.path.realpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", ".venv-peer"))
    venv_python = os.path.join(venv, "bin", "python")
    if os.path.exists(venv_python) and os.path.realpath(sys.prefix) != venv:
        os.execv(venv_python, [venv_python, *sys.argv])
    sys.exit("bench_mitsuba: mitsuba is not installed; run tools/scripts/setup_peer_bench.sh first")

mi.set_variant("llvm_ad_rgb")

REL_MSE_EPSILON = 0.01  # engine/image/metrics.h kRelMseEpsilon
F0 = 0.04
MIN_ALPHA = 1e-3  # engine/reference/brdf.h kMinAlpha


class InputError(Exception):
    pass


# ---------------------------------------------------------------------------------------------
# The manifest and the glTF file, read as engine/scene/manifest.cpp and gltf_loader.cpp do


def load_manifest(path):
    with open(path) as f:
        doc = json.load(f)
    folder = os.path.dirname(os.path.abspath(path))
    m = {"source": path, "name": doc.get("name", os.path.splitext(os.path.basename(path))[0])}
    m["gltf"] = os.path.join(folder, doc["gltf"]) if "gltf" in doc else None
    env = doc.get("environment", {})
    if "file" not in env:
        raise InputError(f"{path}: 'environment.file' is missing")
    m["environment"] = os.path.join(folder, env["file"])
    m["env_rotation_deg"] = float(env.get("rotation_deg", 0.0))
    m["env_intensity"] = float(env.get("intensity", 1.0))
    m["camera"] = doc.get("camera", {})
    m["render"] = doc.get("render", {})
    return m


COMPONENT_DTYPES = {5121: np.uint8, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}
TYPE_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}


def read_accessor(doc, bin_chunk, index, path):
    a = doc["accessors"][index]
    dtype = COMPONENT_DTYPES.get(a["componentType"])
    width = TYPE_WIDTH.get(a["type"])
    if dtype is None or width is None:
        raise InputError(f"{path}: accessor {index}: componentType {a['componentType']} type {a['type']} not supported")
    count = a["count"]
    if "bufferView" not in a:  # all zeros (glTF 2.0, 3.6.2.3); sparse accessors are not used here
        return np.zeros((count, width), dtype)
    view = doc["bufferViews"][a["bufferView"]]
    item = np.dtype(dtype).itemsize * width
    stride = view.get("byteStride", item) or item
    start = view.get("byteOffset", 0) + a.get("byteOffset", 0)
    raw = np.frombuffer(bin_chunk, dtype=np.uint8, count=stride * (count - 1) + item, offset=start)
    rows = np.lib.stride_tricks.as_strided(raw, shape=(count, item), strides=(stride, 1))
    return np.ascontiguousarray(rows).view(dtype).reshape(count, width)


def load_gltf(path):
    """World-space primitives, materials and camera, as engine/scene/gltf_loader.cpp builds them."""
    doc, bin_chunk = glb.read_glb(path)
    materials = []
    for m in doc.get("materials", []):
        pbr = m.get("pbrMetallicRoughness", {})
        base = pbr.get("baseColorFactor", [1.0, 1.0, 1.0, 1.0])
        emission = np.array(m.get("emissiveFactor", [0.0, 0.0, 0.0]), np.float64)
        ext = m.get("extensions", {})
        emission *= ext.get("KHR_materials_emissive_strength", {}).get("emissiveStrength", 1.0)
        materials.append({
            "name": m.get("name", ""),
            "base_color": [float(x) for x in base[:3]],
            "metallic": float(pbr.get("metallicFactor", 1.0)),
            "roughness": float(pbr.get("roughnessFactor", 1.0)),
            "specular": float(ext.get("KHR_materials_specular", {}).get("specularFactor", 1.0)),
            "emission": emission.tolist(),
        })
    default_material = None
    prims, camera = [], None
    dropped = 0
    for node_index, world in glb.node_instances(doc):
        node = doc["nodes"][node_index]
        w = np.array(world, np.float64).reshape(4, 4).T  # glTF: column-major
        linear = w[:3, :3]
        if camera is None and "camera" in node:
            cam = doc["cameras"][node["camera"]]
            if cam.get("type") == "perspective":
                forward = linear @ np.array([0.0, 0.0, -1.0])
                up = linear @ np.array([0.0, 1.0, 0.0])
                eye = w[:3, 3]
                camera = {"eye": eye.tolist(), "target": (eye + forward / np.linalg.norm(forward)).tolist(),
                          "up": (up / np.linalg.norm(up)).tolist(),
                          "yfov_deg": float(np.float32(cam["perspective"]["yfov"] * 180.0 / math.pi))}
        if "mesh" not in node:
            continue
        det = np.linalg.det(linear)
        cofactor = np.stack([np.cross(linear[:, 1], linear[:, 2]), np.cross(linear[:, 2], linear[:, 0]),
                             np.cross(linear[:, 0], linear[:, 1])], axis=1)
        sign = -1.0 if det < 0 else 1.0
        mesh = doc["meshes"][node["mesh"]]
        for k, prim in enumerate(mesh["primitives"]):
            if prim.get("mode", 4) != 4:
                print(f"bench_mitsuba: {path}: mesh {node['mesh']} primitive {k} is not TRIANGLES; skipped")
                continue
            p = read_accessor(doc, bin_chunk, prim["attributes"]["POSITION"], path).astype(np.float64)
            pw = (p @ linear.T + w[:3, 3]).astype(np.float32)
            if "indices" in prim:
                tri = read_accessor(doc, bin_chunk, prim["indices"], path).astype(np.uint32).reshape(-1, 3)
            else:
                tri = np.arange(len(p) // 3 * 3, dtype=np.uint32).reshape(-1, 3)
            if det < 0:
                tri = tri[:, [0, 2, 1]]
            a, b, c = (pw[tri[:, i]].astype(np.float64) for i in range(3))
            cross = np.cross(b - a, c - a)
            keep = ~((tri[:, 0] == tri[:, 1]) | (tri[:, 1] == tri[:, 2]) | (tri[:, 0] == tri[:, 2]) |
                     np.all(cross == 0.0, axis=1))
            dropped += int((~keep).sum())
            tri, cross = tri[keep], cross[keep]
            if "NORMAL" in prim["attributes"]:
                n = read_accessor(doc, bin_chunk, prim["attributes"]["NORMAL"], path).astype(np.float64)
                n = sign * (n @ cofactor.T)
            else:  # smooth, area-weighted, after the winding fix
                n = np.zeros_like(p)
                for i in range(3):
                    np.add.at(n, tri[:, i], cross)
            length = np.linalg.norm(n, axis=1, keepdims=True)
            ok = (length[:, 0] > 0) & np.isfinite(length[:, 0])
            n = np.where(ok[:, None], n / np.where(ok, length[:, 0], 1.0)[:, None], [0.0, 1.0, 0.0])
            if "material" in prim:
                mat = prim["material"]
            else:
                if default_material is None:
                    default_material = len(materials)
                    materials.append({"name": "default", "base_color": [0.8] * 3, "metallic": 1.0, "roughness": 1.0,
                                      "specular": 1.0, "emission": [0.0] * 3})
                mat = default_material
            prims.append({"name": f"{node.get('name', node_index)}/{mesh.get('name', node['mesh'])}/{k}",
                          "positions": pw, "normals": n.astype(np.float32), "triangles": tri, "material": mat})
    if not prims:
        raise InputError(f"{path}: no triangles")
    allp = np.concatenate([q["positions"] for q in prims])
    return {"primitives": prims, "materials": materials, "camera": camera, "dropped": dropped,
            "bounds": (allp.min(axis=0), allp.max(axis=0))}


def resolve_camera(manifest, scene):
    """engine/scene/manifest.cpp resolve_camera: the manifest's keys over the glTF camera."""
    c = {"eye": [1.6, 1.1, 2.2], "target": [0.0, 0.3, 0.0], "up": [0.0, 1.0, 0.0], "yfov_deg": 40.0}
    if scene and scene["camera"]:
        c = dict(scene["camera"])
    elif scene:
        lo, hi = scene["bounds"]
        centre = 0.5 * (lo + hi)
        radius = max(0.5 * float(np.linalg.norm(hi - lo)), 1e-6)
        c["yfov_deg"] = 40.0
        distance = 1.1 * radius / math.sin(0.5 * math.radians(40.0))
        d = np.array([0.6, 0.45, 1.0])
        c["eye"] = (centre + distance * d / np.linalg.norm(d)).tolist()
        c["target"] = centre.tolist()
        c["up"] = [0.0, 1.0, 0.0]
    for key in ("eye", "target", "up", "yfov_deg"):
        if key in manifest["camera"]:
            c[key] = manifest["camera"][key]
    return c


# ---------------------------------------------------------------------------------------------
# The glTF 2.0 reference BRDF as a Mitsuba BSDF (engine/reference/brdf.cpp, in float32)


def _schlick_weight(v_dot_h):
    m = dr.clip(1.0 - v_dot_h, 0.0, 1.0)
    m2 = m * m
    return m2 * m2 * m


class GltfReferenceBsdf(mi.BSDF):
    """f = mix((1 - s F) base / pi + s F D V, D V (base + (1 - base)(1 - |v.h|)^5), metallic)."""

    def __init__(self, props):
        mi.BSDF.__init__(self, props)
        self.base = [props.get("base_r", 0.8), props.get("base_g", 0.8), props.get("base_b", 0.8)]
        self.metallic = float(props.get("metallic", 0.0))
        self.roughness = float(props.get("roughness", 1.0))
        self.specular = float(props.get("specular", 1.0))
        r = min(max(self.roughness, 0.0), 1.0)
        self.alpha = max(r * r, MIN_ALPHA)
        self.base_luminance = 0.2126 * self.base[0] + 0.7152 * self.base[1] + 0.0722 * self.base[2]
        diffuse = mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide | mi.BSDFFlags.BackSide
        glossy = mi.BSDFFlags.GlossyReflection | mi.BSDFFlags.FrontSide | mi.BSDFFlags.BackSide
        self.m_components = [diffuse, glossy]
        self.m_flags = diffuse | glossy

    # The frame our tracer shades in: the geometric normal turned toward the viewer, the shading
    # normal turned with it, and the geometric normal where the shading normal faces away.
    def _frame(self, si):
        wo = si.to_world(si.wi)  # toward the viewer
        ng = mi.Vector3f(si.n)
        side = dr.select(dr.dot(ng, wo) > 0.0, 1.0, -1.0)
        ng = ng * side
        ns = mi.Vector3f(si.sh_frame.n) * side
        n = dr.select(dr.dot(ns, wo) > 0.0, ns, ng)
        return wo, ng, n

    def _d(self, n_dot_h):
        a2 = self.alpha * self.alpha
        d = n_dot_h * n_dot_h * (a2 - 1.0) + 1.0
        return dr.select(n_dot_h > 0.0, a2 / (dr.pi * d * d), 0.0)

    def _g1(self, n_dot_v):
        a2 = self.alpha * self.alpha
        return dr.select(n_dot_v > 0.0,
                         2.0 * n_dot_v / (n_dot_v + dr.safe_sqrt(a2 + (1.0 - a2) * n_dot_v * n_dot_v)), 0.0)

    def _brdf(self, n, wo, wi):
        """f(wo, wi) without the cosine; zero unless both are above n."""
        n_dot_l = dr.dot(n, wi)
        n_dot_v = dr.dot(n, wo)
        h = dr.normalize(wi + wo)
        v_dot_h = dr.abs(dr.dot(wo, h))
        a2 = self.alpha * self.alpha
        gv = n_dot_l * dr.safe_sqrt(n_dot_v * n_dot_v * (1.0 - a2) + a2)
        gl = n_dot_v * dr.safe_sqrt(n_dot_l * n_dot_l * (1.0 - a2) + a2)
        s = gv + gl
        vis = dr.select(s > 0.0, 0.5 / s, 0.0)
        spec = self._d(dr.dot(n, h)) * vis
        fw = _schlick_weight(v_dot_h)
        fresnel = self.specular * (F0 + (1.0 - F0) * fw)
        base = mi.Color3f(*self.base)
        dielectric = (1.0 - fresnel) * base * dr.inv_pi + fresnel * spec
        metal = spec * (base + (1.0 - base) * fw)
        f = dr.lerp(dielectric, metal, self.metallic)
        return dr.select((n_dot_l > 0.0) & (n_dot_v > 0.0), f, 0.0)

    def _specular_probability(self, n_dot_v):
        fresnel = self.specular * (F0 + (1.0 - F0) * _schlick_weight(dr.clip(n_dot_v, 0.0, 1.0)))
        w_spec = fresnel * (1.0 - self.metallic) + self.metallic
        w_diff = (1.0 - self.metallic) * (1.0 - fresnel) * self.base_luminance
        p = dr.clip(w_spec / (w_spec + w_diff), 0.1, 0.9)
        p = dr.select(w_diff <= 0.0, 1.0, p)
        return dr.select(w_spec <= 0.0, 0.0, p)

    def _pdf(self, n, wo, wi):
        n_dot_v = dr.dot(n, wo)
        n_dot_l = dr.dot(n, wi)
        ps = self._specular_probability(n_dot_v)
        h = dr.normalize(wi + wo)
        spec = self._g1(n_dot_v) * self._d(dr.dot(n, h)) / (4.0 * n_dot_v)
        pdf = (1.0 - ps) * n_dot_l * dr.inv_pi + dr.select(ps > 0.0, ps * spec, 0.0)
        return dr.select((n_dot_v > 0.0) & (n_dot_l > 0.0), pdf, 0.0)

    def _visible_normal(self, v, u):
        """Heitz 2018 (JCGT 7(4)), v in the local frame (z = n)."""
        a = self.alpha
        vh = dr.normalize(mi.Vector3f(a * v.x, a * v.y, v.z))
        len2 = vh.x * vh.x + vh.y * vh.y
        t1 = dr.select(len2 > 0.0, mi.Vector3f(-vh.y, vh.x, 0.0) * dr.rsqrt(dr.maximum(len2, 1e-30)),
                       mi.Vector3f(1.0, 0.0, 0.0))
        t2 = dr.cross(vh, t1)
        r = dr.sqrt(u.x)
        sin_phi, cos_phi = dr.sincos(2.0 * dr.pi * u.y)
        p1 = r * cos_phi
        p2 = r * sin_phi
        s = 0.5 * (1.0 + vh.z)
        p2 = (1.0 - s) * dr.safe_sqrt(1.0 - p1 * p1) + s * p2
        nh = p1 * t1 + p2 * t2 + dr.safe_sqrt(1.0 - p1 * p1 - p2 * p2) * vh
        return dr.normalize(mi.Vector3f(a * nh.x, a * nh.y, dr.maximum(0.0, nh.z)))

    def sample(self, ctx, si, sample1, sample2, active=True):
        wo, ng, n = self._frame(si)
        n_dot_v = dr.dot(n, wo)
        frame = mi.Frame3f(n)
        choose_specular = sample1 < self._specular_probability(n_dot_v)
        h = frame.to_world(self._visible_normal(frame.to_local(wo), sample2))
        wi_specular = 2.0 * dr.dot(wo, h) * h - wo
        wi_diffuse = frame.to_world(mi.warp.square_to_cosine_hemisphere(sample2))
        wi = dr.normalize(dr.select(choose_specular, wi_specular, wi_diffuse))
        pdf = self._pdf(n, wo, wi)
        valid = active & (n_dot_v > 0.0) & (pdf > 0.0) & (dr.dot(wi, ng) > 0.0)
        bs = dr.zeros(mi.BSDFSample3f)
        bs.wo = si.to_local(wi)
        bs.pdf = dr.select(valid, pdf, 0.0)
        bs.eta = 1.0
        bs.sampled_component = dr.select(choose_specular, mi.UInt32(1), mi.UInt32(0))
        bs.sampled_type = dr.select(choose_specular, mi.UInt32(+mi.BSDFFlags.GlossyReflection),
                                    mi.UInt32(+mi.BSDFFlags.DiffuseReflection))
        weight = self._brdf(n, wo, wi) * (dr.dot(n, wi) / pdf)
        return bs, dr.select(valid, weight, 0.0)

    def _eval_pdf(self, si, wo_local, active):
        wo, ng, n = self._frame(si)
        wi = si.to_world(wo_local)
        valid = active & (dr.dot(wi, ng) > 0.0)
        value = self._brdf(n, wo, wi) * dr.dot(n, wi)
        return dr.select(valid, value, 0.0), dr.select(valid, self._pdf(n, wo, wi), 0.0)

    def eval(self, ctx, si, wo, active=True):
        return self._eval_pdf(si, wo, active)[0]

    def pdf(self, ctx, si, wo, active=True):
        return self._eval_pdf(si, wo, active)[1]

    def eval_pdf(self, ctx, si, wo, active=True):
        return self._eval_pdf(si, wo, active)

    def eval_diffuse_reflectance(self, si, active=True):
        return mi.Color3f(*self.base)  # the albedo guide for the denoiser

    def traverse(self, callback):
        pass

    def parameters_changed(self, keys):
        pass

    def to_string(self):
        return (f"GltfReferenceBsdf[base_color={self.base}, metallic={self.metallic}, roughness={self.roughness}, "
                f"specular={self.specular}]")


mi.register_bsdf("gltf_reference", lambda props: GltfReferenceBsdf(props))


def make_bsdf(material):
    r, g, b = material["base_color"]
    return mi.load_dict({"type": "gltf_reference", "base_r": r, "base_g": g, "base_b": b,
                         "metallic": material["metallic"], "roughness": material["roughness"],
                         "specular": material["specular"]})


# ---------------------------------------------------------------------------------------------
# The BSDF check: against a float64 numpy transcription of engine/reference/brdf.cpp


def ref_brdf_eval(m, n, wo, wi):
    dot = lambda a, b: np.sum(a * b, axis=-1)  # noqa: E731
    n_dot_l, n_dot_v = dot(n, wi), dot(n, wo)
    h = wi + wo
    h /= np.linalg.norm(h, axis=-1, keepdims=True)
    v_dot_h = np.abs(dot(wo, h))
    r = min(max(m["roughness"], 0.0), 1.0)
    alpha = max(r * r, MIN_ALPHA)
    a2 = alpha * alpha
    n_dot_h = dot(n, h)
    dd = n_dot_h * n_dot_h * (a2 - 1.0) + 1.0
    d = np.where(n_dot_h > 0, a2 / (np.pi * dd * dd), 0.0)
    gv = n_dot_l * np.sqrt(np.maximum(n_dot_v * n_dot_v * (1 - a2) + a2, 0))
    gl = n_dot_v * np.sqrt(np.maximum(n_dot_l * n_dot_l * (1 - a2) + a2, 0))
    s = gv + gl
    v = np.where(s > 0, 0.5 / np.where(s > 0, s, 1), 0.0)
    spec = (d * v)[:, None]
    mm = np.clip(1.0 - v_dot_h, 0, 1)
    fw = (mm ** 5)[:, None]
    fresnel = m["specular"] * (F0 + (1 - F0) * fw)
    base = np.array(m["base_color"])[None, :]
    dielectric = (1 - fresnel) * base / np.pi + fresnel * spec
    metal = spec * (base + (1 - base) * fw)
    f = dielectric + (metal - dielectric) * m["metallic"]
    return np.where(((n_dot_l > 0) & (n_dot_v > 0))[:, None], f, 0.0)


def ref_brdf_pdf(m, n, wo, wi):
    dot = lambda a, b: np.sum(a * b, axis=-1)  # noqa: E731
    n_dot_v, n_dot_l = dot(n, wo), dot(n, wi)
    lum = 0.2126 * m["base_color"][0] + 0.7152 * m["base_color"][1] + 0.0722 * m["base_color"][2]
    mm = np.clip(1 - np.clip(n_dot_v, 0, 1), 0, 1)
    fresnel = m["specular"] * (F0 + (1 - F0) * mm ** 5)
    ws = fresnel * (1 - m["metallic"]) + m["metallic"]
    wd = (1 - m["metallic"]) * (1 - fresnel) * lum
    ps = np.where(ws <= 0, 0.0, np.where(wd <= 0, 1.0, np.clip(ws / np.where(ws + wd > 0, ws + wd, 1), 0.1, 0.9)))
    r = min(max(m["roughness"], 0.0), 1.0)
    alpha = max(r * r, MIN_ALPHA)
    a2 = alpha * alpha
    h = wi + wo
    h /= np.linalg.norm(h, axis=-1, keepdims=True)
    n_dot_h = dot(n, h)
    dd = n_dot_h * n_dot_h * (a2 - 1.0) + 1.0
    d = np.where(n_dot_h > 0, a2 / (np.pi * dd * dd), 0.0)
    g1 = np.where(n_dot_v > 0, 2 * n_dot_v / (n_dot_v + np.sqrt(a2 + (1 - a2) * n_dot_v * n_dot_v)), 0.0)
    pdf = (1 - ps) * n_dot_l / np.pi + np.where(ps > 0, ps * g1 * d / (4 * np.where(n_dot_v > 0, n_dot_v, 1)), 0.0)
    return np.where((n_dot_v > 0) & (n_dot_l > 0), pdf, 0.0)


def _soa(a):
    """(N, 3) numpy -> the (3, N) float32 layout Dr.Jit arrays are made from."""
    return np.ascontiguousarray(np.asarray(a).T, dtype=np.float32)


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def check_bsdf(materials, count=200000, seed=7):
    """Mitsuba's BSDF against the transcription, and its sampling against its own pdf. Returns ok."""
    rng = np.random.default_rng(seed)
    tests = list(materials) + [
        {"name": f"random{i}", "base_color": rng.uniform(0, 1, 3).tolist(), "metallic": float(rng.choice([0, 1, rng.uniform()])),
         "roughness": float(rng.choice([0.0, 0.05, 0.3, rng.uniform(), 1.0])), "specular": float(rng.choice([1.0, 0.5, 0.0]))}
        for i in range(8)]
    ok = True
    ctx = mi.BSDFContext()
    print("bench_mitsuba: BSDF check: Mitsuba (float32) vs engine/reference/brdf.cpp transcribed (float64)")
    for m in tests:
        bsdf = make_bsdf(m)
        ng = _unit(rng.normal(size=(count, 3)))
        # Shading normals: mostly tilted up to ~30 degrees from the geometric one, some turned away.
        ns = _unit(ng + 0.35 * rng.normal(size=(count, 3)))
        wo = _unit(rng.normal(size=(count, 3)))
        wi = _unit(rng.normal(size=(count, 3)))
        # Our tracer's frame: geometric normal toward the viewer, shading normal along, fallback.
        side = np.where(np.sum(ng * wo, -1) > 0, 1.0, -1.0)[:, None]
        ngo, nso = ng * side, ns * side
        n = np.where((np.sum(nso * wo, -1) > 0)[:, None], nso, ngo)
        valid = np.sum(wi * ngo, -1) > 0
        f_ref = ref_brdf_eval(m, n, wo, wi) * np.maximum(np.sum(n * wi, -1), 0)[:, None]
        f_ref = np.where(valid[:, None], f_ref, 0.0)
        pdf_ref = np.where(valid, ref_brdf_pdf(m, n, wo, wi), 0.0)

        si = dr.zeros(mi.SurfaceInteraction3f, count)
        si.n = mi.Normal3f(_soa(ng))
        si.sh_frame = mi.Frame3f(mi.Normal3f(_soa(ns)))
        si.wi = si.to_local(mi.Vector3f(_soa(wo)))
        value, pdf = bsdf.eval_pdf(ctx, si, si.to_local(mi.Vector3f(_soa(wi))))
        f_mi = np.array(value).reshape(3, -1).T.astype(np.float64)
        pdf_mi = np.array(pdf).astype(np.float64)
        scale = np.maximum(np.abs(f_ref), 1e-3 * np.abs(f_ref).max())
        # float32 against float64: compare away from the BRDF's steep places (half-vector near the
        # normal of an almost-mirror), where a 1e-7 change of direction moves D by percents.
        err_f = np.abs(f_mi - f_ref) / scale
        err_p = np.abs(pdf_mi - pdf_ref) / np.maximum(pdf_ref, 1e-3 * pdf_ref.max())
        smooth = m["roughness"] >= 0.2
        tol = 2e-3 if smooth else 5e-2
        q_f, q_p = np.quantile(err_f, 0.999), np.quantile(err_p, 0.999)
        support = np.mean((f_ref.max(-1) > 0) == (f_mi.max(-1) > 0))

        # Sampling: for one viewer direction per material and many samples, the mean weight
        # (f cos / pdf) must equal the directional albedo integrated by uniform hemisphere samples,
        # also with a weighting function of wi; and pdf(sample) must equal eval_pdf's pdf.
        wo1 = _unit(np.array([0.3, 0.2, 0.9]))
        ns1 = np.array([0.0, 0.0, 1.0])
        ng1 = _unit(np.array([0.1, 0.0, 1.0]))
        k = count
        si1 = dr.zeros(mi.SurfaceInteraction3f, k)
        si1.n = mi.Normal3f(_soa(np.tile(ng1, (k, 1))))
        si1.sh_frame = mi.Frame3f(mi.Normal3f(_soa(np.tile(ns1, (k, 1)))))
        si1.wi = si1.to_local(mi.Vector3f(_soa(np.tile(wo1, (k, 1)))))
        bs, weight = bsdf.sample(ctx, si1, mi.Float(rng.uniform(size=k).astype(np.float32)),
                                 mi.Point2f(rng.uniform(size=(2, k)).astype(np.float32)))
        w_mi = np.array(weight).reshape(3, -1).T.astype(np.float64)
        wi_s = np.array(si1.to_world(bs.wo)).reshape(3, -1).T.astype(np.float64)
        pdf_s = np.array(bs.pdf).astype(np.float64)
        _, pdf_again = bsdf.eval_pdf(ctx, si1, bs.wo)
        pdf_again = np.array(pdf_again).astype(np.float64)
        good = pdf_s > 0
        pdf_consistent = np.quantile(np.abs(pdf_s[good] - pdf_again[good]) / pdf_s[good], 0.999) if good.any() else 0.0
        g = (1.0 + wi_s[:, 0]) ** 2
        est_s = [w_mi.mean(0), (w_mi * g[:, None]).mean(0)]
        u = _unit(rng.normal(size=(4 * k, 3)))
        u *= np.where(np.sum(u * ng1, -1) > 0, 1.0, -1.0)[:, None]  # the hemisphere above ng
        n1 = np.tile(ns1 if np.dot(ns1, wo1) > 0 else ng1, (4 * k, 1))
        fu = ref_brdf_eval(m, n1, np.tile(wo1, (4 * k, 1)), u) * np.maximum(np.sum(n1 * u, -1), 0)[:, None] * 2 * np.pi
        gu = (1.0 + u[:, 0]) ** 2
        est_u = [fu.mean(0), (fu * gu[:, None]).mean(0)]
        sd_u = [fu.std(0) / math.sqrt(4 * k), (fu * gu[:, None]).std(0) / math.sqrt(4 * k)]
        sd_s = [w_mi.std(0) / math.sqrt(k), (w_mi * g[:, None]).std(0) / math.sqrt(k)]
        z = max(float(np.max(np.abs(est_s[i] - est_u[i]) / np.sqrt(sd_u[i] ** 2 + sd_s[i] ** 2 + 1e-30))) for i in range(2))
        this_ok = q_f < tol and q_p < tol and support > 0.9999 and pdf_consistent < 1e-3 and z < 5.0
        ok &= this_ok
        print(f"  {m['name']:<14} base {np.round(m['base_color'], 3).tolist()} metallic {m['metallic']:.2f} "
              f"roughness {m['roughness']:.2f} specular {m['specular']:.1f}: f rel.err 99.9% {q_f:.1e}, "
              f"pdf {q_p:.1e}, same support {support * 100:.3f}%, sample pdf {pdf_consistent:.1e}, "
              f"albedo {est_s[0].mean():.4f} (sampled) vs {est_u[0].mean():.4f} (uniform), |z| max {z:.1f}"
              f"{'' if this_ok else '  <-- FAIL'}")
    print(f"bench_mitsuba: BSDF check {'passed' if ok else 'FAILED'}")
    return ok


# ---------------------------------------------------------------------------------------------
# The Mitsuba scene


def environment_bitmap(path):
    """The map resampled to 2H + 1 rows: Mitsuba's bilinear lookup on it is ours on the original."""
    src = np.array(mi.Bitmap(path).convert(mi.Bitmap.PixelFormat.RGB, mi.Struct.Type.Float32, False), np.float32)
    src = np.where(np.isfinite(src) & (src > 0), src, 0.0).astype(np.float32)  # as load_environment_map
    h, w, _ = src.shape
    out = np.empty((2 * h + 1, w, 3), np.float32)
    out[1::2] = src
    out[2:-1:2] = 0.5 * (src[:-1] + src[1:])
    out[0] = src[0]
    out[-1] = src[-1]
    return mi.Bitmap(out), (w, h)


def build_scene(manifest, scene, camera, width, height, max_depth, spp):
    d = {"type": "scene"}
    bsdfs = [make_bsdf(m) for m in scene["materials"]] if scene else []
    if scene:
        for m in scene["materials"]:
            if max(m["emission"]) > 0:
                raise InputError(f"material '{m['name']}' is emissive: emitting surfaces are not set up for Mitsuba here "
                                 "(the paper scene has none); extend build_scene and check it against a truth first")
        for i, p in enumerate(scene["primitives"]):
            props = mi.Properties()
            props["bsdf"] = bsdfs[p["material"]]
            mesh = mi.Mesh(p["name"], len(p["positions"]), len(p["triangles"]), props, has_vertex_normals=True)
            params = mi.traverse(mesh)
            params["vertex_positions"] = mi.Float(p["positions"].ravel())
            params["faces"] = mi.UInt32(p["triangles"].ravel())
            params["vertex_normals"] = mi.Float(p["normals"].ravel())
            params.update()
            d[f"mesh{i}"] = mesh
    bitmap, _ = environment_bitmap(manifest["environment"])
    env = {"type": "envmap", "bitmap": bitmap, "scale": manifest["env_intensity"]}
    if manifest["env_rotation_deg"] != 0.0:
        env["to_world"] = mi.ScalarTransform4f().rotate([0.0, 1.0, 0.0], manifest["env_rotation_deg"])
    d["environment"] = env
    d["sensor"] = {
        "type": "perspective", "fov_axis": "y", "fov": float(camera["yfov_deg"]), "near_clip": 1e-3, "far_clip": 1e5,
        "to_world": mi.ScalarTransform4f().look_at(origin=camera["eye"], target=camera["target"], up=camera["up"]),
        "sampler": {"type": "independent", "sample_count": spp},
        "film": {"type": "hdrfilm", "width": width, "height": height, "pixel_format": "rgb",
                 "component_format": "float32", "rfilter": {"type": "box"}},
    }
    d["integrator"] = {"type": "path", "max_depth": max_depth, "hide_emitters": False}
    return mi.load_dict(d)


def render(scene, spp, seed):
    """One render, to the host (which waits for its kernels). Returns (H, W, C) float32."""
    return np.array(mi.render(scene, spp=spp, seed=seed), dtype=np.float32)


# ---------------------------------------------------------------------------------------------
# Truth, metrics, interpolation


def load_truth(path):
    bmp = mi.Bitmap(path)
    names = [f.name for f in bmp.struct_()]
    data = np.array(bmp, dtype=np.float32)
    need = ["R", "G", "B", "coverage"]
    missing = [c for c in need if c not in names]
    if missing:
        raise InputError(f"{path}: channels {missing} missing; expected an image written by `reference`")
    rgb = np.stack([data[..., names.index(c)] for c in "RGB"], axis=-1)
    var = None
    if all(f"variance.{c}" in names for c in "RGB"):
        var = np.stack([data[..., names.index(f"variance.{c}")] for c in "RGB"], axis=-1)
    meta = {}
    try:
        meta = {k: str(v) for k, v in bmp.metadata().items()}
    except Exception:  # noqa: BLE001 (metadata is only printed)
        pass
    return {"rgb": rgb, "variance": var, "coverage": data[..., names.index("coverage")], "metadata": meta}


def rel_mse(x, y, mask=None):
    """engine/image/metrics.cpp compare_images total.rel_mse: over the channels of the included pixels."""
    e = (x.astype(np.float64) - y) ** 2 / (y.astype(np.float64) ** 2 + REL_MSE_EPSILON)
    e = np.where(np.isfinite(x), e, np.inf)
    if mask is not None:
        e = e[mask]
    return float(e.mean())


def errors(img, truth):
    return rel_mse(img, truth["rgb"]), rel_mse(img, truth["rgb"], truth["coverage"] > 0.5)


def first_reach(points, key_x, target):
    """(x, how) where relMSE on surfaces first reaches target, log-log interpolated between points."""
    for i, p in enumerate(points):
        if p["relmse_surfaces"] <= target:
            if i == 0:
                return p[key_x], "<="
            q = points[i - 1]
            lx0, lx1 = math.log(q[key_x]), math.log(p[key_x])
            ly0, ly1 = math.log(q["relmse_surfaces"]), math.log(p["relmse_surfaces"])
            return math.exp(lx0 + (math.log(target) - ly0) * (lx1 - lx0) / (ly1 - ly0)), ""
    return (points[-1][key_x], ">") if points else (float("nan"), "")


def machine_description():
    model = platform.processor() or "?"
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=False).stdout
        for line in out.splitlines():
            if line.startswith("Model name:"):
                model = line.split(":", 1)[1].strip()
    except OSError:
        pass
    return f"{model}, {os.cpu_count()} cores"


def busy_cpu_seconds():
    """CPU seconds all processes have used since boot (/proc/stat; 0 where there is none)."""
    try:
        with open("/proc/stat") as f:
            v = [int(x) for x in f.readline().split()[1:]]
    except OSError:
        return 0.0
    busy = v[0] + v[1] + v[2] + v[5] + v[6] + (v[7] if len(v) > 7 else 0)  # user nice system irq softirq steal
    return busy / os.sysconf("SC_CLK_TCK")


def wait_for_idle(waiting, idle_s=0.5, step_s=0.1, threshold=0.1):
    """Sleeps until other processes have used under `threshold` of the CPUs for idle_s, or the
    run's waiting budget (waiting["budget_s"], shared by all calls) is spent."""
    if waiting["waited_s"] >= waiting["budget_s"]:
        return
    start = time.perf_counter()
    quiet = 0.0
    prev = busy_cpu_seconds()
    while quiet < idle_s and waiting["waited_s"] + (time.perf_counter() - start) < waiting["budget_s"]:
        time.sleep(step_s)
        now = busy_cpu_seconds()
        quiet = quiet + step_s if (now - prev) <= threshold * step_s * (os.cpu_count() or 1) else 0.0
        prev = now
    waiting["waited_s"] += time.perf_counter() - start


def own_cpu_seconds():
    t = os.times()
    return t.user + t.system


def write_exr(path, img):
    mi.Bitmap(np.ascontiguousarray(img[..., :3], dtype=np.float32)).write(path)


# ---------------------------------------------------------------------------------------------


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", required=True, help="scene manifest (.json)")
    ap.add_argument("--truth", required=True, help="converged truth EXR from `reference --jitter` (R, G, B, coverage)")
    ap.add_argument("--width", type=int, default=128)
    ap.add_argument("--height", type=int, default=128)
    ap.add_argument("--spp", default="1,2,4,8,16,32,64,128,256", help="comma-separated sample counts")
    ap.add_argument("--out", default="out/mitsuba")
    ap.add_argument("--repeats", type=int, default=3, help="timed renders per sample count (errors: their mean)")
    ap.add_argument("--mode", choices=["combined", "direct"], default="combined",
                    help="combined: path max_depth 3 (direct + one bounce); direct: max_depth 2")
    ap.add_argument("--threads", type=int, default=os.cpu_count(), help="Dr.Jit threads (default: all cores)")
    ap.add_argument("--target", type=float, default=0.004, help="relMSE on surfaces for the equal-error points")
    ap.add_argument("--converged-spp", type=int, default=1024,
                    help="the converged comparison: renders of this many spp against the truth (0: skip)")
    ap.add_argument("--converged-renders", type=int, default=2,
                    help="independent converged renders (two or more also estimate Mitsuba's own noise)")
    ap.add_argument("--max-foreign", type=float, default=0.1,
                    help="a timed render during which other processes used more than this share of the CPUs is "
                         "rendered again (after waiting for them to be idle), while --quiet-wait-total lasts")
    ap.add_argument("--quiet-wait-total", type=float, default=900.0,
                    help="seconds the run may spend waiting for other processes to be idle (0: never wait)")
    ap.add_argument("--check-bsdf", action="store_true", help="run the BSDF check first (fails the run if it fails)")
    ap.add_argument("--no-oidn", action="store_true", help="skip the denoised curve")
    args = ap.parse_args()

    load_start = os.getloadavg()[0]
    dr.set_thread_count(args.threads)
    spps = [int(s) for s in args.spp.split(",") if s.strip()]
    os.makedirs(args.out, exist_ok=True)
    max_depth = 3 if args.mode == "combined" else 2

    t0 = time.perf_counter()
    manifest = load_manifest(args.scene)
    scene = load_gltf(manifest["gltf"]) if manifest["gltf"] else None
    camera = resolve_camera(manifest, scene)
    truth = load_truth(args.truth)
    if truth["rgb"].shape[:2] != (args.height, args.width):
        raise InputError(f"{args.truth} is {truth['rgb'].shape[1]}x{truth['rgb'].shape[0]}, "
                         f"expected {args.width}x{args.height}")
    tm = truth["metadata"]
    truth_mode = tm.get("sgbounce:reference:mode")
    if truth_mode and truth_mode != args.mode:
        print(f"bench_mitsuba: warning: the truth's mode is {truth_mode}, this run's {args.mode}")
    if tm.get("sgbounce:reference:jitter") not in (None, "1", "True", "true"):
        print("bench_mitsuba: warning: the truth was rendered at pixel centres (no --jitter); it is no box-filtered truth")
    truth_noise = {}
    if truth["variance"] is not None:
        y = truth["rgb"].astype(np.float64)
        r = truth["variance"] / (y ** 2 + REL_MSE_EPSILON)
        truth_noise = {"all": float(r.mean()), "surfaces": float(r[truth["coverage"] > 0.5].mean())}
    ntri = sum(len(p["triangles"]) for p in scene["primitives"]) if scene else 0
    print(f"bench_mitsuba: {manifest['name']}: {ntri} triangles in {len(scene['primitives']) if scene else 0} "
          f"primitives, {len(scene['materials']) if scene else 0} materials; camera eye {np.round(camera['eye'], 4).tolist()} "
          f"target {np.round(camera['target'], 4).tolist()} up {np.round(camera['up'], 4).tolist()} "
          f"yfov {camera['yfov_deg']:.4f} deg; environment {os.path.basename(manifest['environment'])} rotation "
          f"{manifest['env_rotation_deg']} deg intensity {manifest['env_intensity']}")
    print(f"bench_mitsuba: truth {args.truth}: spp {tm.get('sgbounce:reference:spp', '?')}, mode "
          f"{truth_mode or '?'}, own noise (mean variance / (y^2 + 0.01)) "
          f"{truth_noise.get('surfaces', float('nan')):.3e} surfaces, {truth_noise.get('all', float('nan')):.3e} all")

    if args.check_bsdf and scene:
        if not check_bsdf(scene["materials"]):
            sys.exit(1)

    ms = build_scene(manifest, scene, camera, args.width, args.height, max_depth, spps[0])
    print(f"bench_mitsuba: Mitsuba {mi.__version__} ({mi.variant()}), Dr.Jit {dr.__version__}, {dr.thread_count()} "
          f"threads; scene loaded in {time.perf_counter() - t0:.2f} s")

    # The denoised curve: the same path render (the same seed: the same noisy image as the plain
    # curve's), then the guides from a second pass with the `aov` integrator alone (albedo = our
    # BSDF's base colour, shading normal; the same spp and seed, so the same sub-pixel positions),
    # then OIDN's RT filter, HDR, quality high, the guides prefiltered (they carry edge noise).
    # The second pass costs 0.003-0.03 s at 1-64 spp here; wrapping the path integrator in the
    # aov integrator instead gives all in one pass but doubled the path render's time.
    pipelines = [("mitsuba", lambda spp, seed: render(ms, spp, seed))]
    if not args.no_oidn:
        import pyoidn

        aov_integrator = mi.load_dict({"type": "aov", "aovs": "albedo:albedo,nn:sh_normal"})
        guides = np.array(mi.render(ms, integrator=aov_integrator, spp=1, seed=0), dtype=np.float32)
        names = [f.name for f in ms.sensors()[0].film().bitmap().struct_()]
        if len(names) == guides.shape[-1] + 3 and names[:3] == ["R", "G", "B"]:
            names = names[3:]  # the film lists R, G, B, which an aov integrator alone leaves out of the tensor
        if len(names) != guides.shape[-1] or not all(f"albedo.{c}" in names and f"nn.{d}" in names
                                                     for c, d in zip("RGB", "XYZ")):
            raise RuntimeError(f"the aov pass gave channels {names} for a render of {guides.shape[-1]}; "
                               "expected albedo.R/G/B and nn.X/Y/Z")
        albedo_at = [names.index(f"albedo.{c}") for c in "RGB"]
        normal_at = [names.index(f"nn.{c}") for c in "XYZ"]

        def render_denoised(spp, seed):
            color = np.ascontiguousarray(render(ms, spp, seed)[..., :3])
            g = np.array(mi.render(ms, integrator=aov_integrator, spp=spp, seed=seed), dtype=np.float32)
            albedo = np.ascontiguousarray(np.clip(g[..., albedo_at], 0.0, 1.0))
            normal = np.ascontiguousarray(np.clip(g[..., normal_at], -1.0, 1.0))
            return pyoidn.denoise(color, albedo=albedo, normal=normal, hdr=True)

        pipelines.append(("mitsuba+oidn", render_denoised))

    # Converged comparison first (its renders also warm the kernels up). Per region: the relMSE of
    # one render against the truth; what noise alone would give (Mitsuba's own noise, half the
    # relMSE between two independent renders, plus the truth's, from its variance channels); and
    # the relMSE of the renders' mean (less of Mitsuba's noise: a bias stays).
    converged = None
    if args.converged_spp > 0:
        imgs = []
        for k in range(max(1, args.converged_renders)):
            t = time.perf_counter()
            imgs.append(render(ms, args.converged_spp, 1000 + k)[..., :3])
            print(f"bench_mitsuba: converged render {k + 1}/{args.converged_renders}: {args.converged_spp} spp in "
                  f"{time.perf_counter() - t:.2f} s")
        write_exr(os.path.join(args.out, f"mitsuba-{args.converged_spp}spp-converged.exr"), imgs[0])
        mean_img = np.mean(imgs, axis=0)
        regions = {"surfaces": truth["coverage"] > 0.5, "all": np.ones(truth["coverage"].shape, bool),
                   "background": truth["coverage"] <= 0.5}
        pairs = [(imgs[i], imgs[i + 1]) for i in range(0, len(imgs) - 1, 2)]
        converged = {"spp": args.converged_spp, "renders": len(imgs), "regions": {}}
        print(f"bench_mitsuba: converged ({len(imgs)} x {args.converged_spp} spp) against the truth, relMSE:")
        for name, mask in regions.items():
            if not mask.any():
                continue
            r = {"pixels": int(mask.sum()),
                 "single": float(np.mean([rel_mse(im, truth["rgb"], mask) for im in imgs])),
                 "mean_of_renders": rel_mse(mean_img, truth["rgb"], mask),
                 "ratio": (mean_img[mask].sum(0) / truth["rgb"][mask].sum(0)).tolist()}
            if truth["variance"] is not None:
                y = truth["rgb"].astype(np.float64)
                r["truth_noise"] = float((truth["variance"] / (y ** 2 + REL_MSE_EPSILON))[mask].mean())
            if pairs:
                r["own_noise"] = float(np.mean([rel_mse(a, b, mask) for a, b in pairs]) / 2)
                if "truth_noise" in r:
                    r["expected_single"] = r["own_noise"] + r["truth_noise"]
                    r["expected_mean"] = r["own_noise"] / len(imgs) + r["truth_noise"]
            converged["regions"][name] = r
            expect = (f" (noise alone: {r['expected_single']:.3e}; Mitsuba's own {r['own_noise']:.3e}, the truth's "
                      f"{r['truth_noise']:.3e})" if "expected_single" in r else "")
            expect_mean = f" (noise alone: {r['expected_mean']:.3e})" if "expected_mean" in r else ""
            print(f"  {name:<10} {r['pixels']:>6} px: one render {r['single']:.3e}{expect}; mean of "
                  f"{len(imgs)} {r['mean_of_renders']:.3e}{expect_mean}; sum Mitsuba / sum truth per channel "
                  f"{np.round(r['ratio'], 4).tolist()}")

    # The curves. Every sample count is rendered once untimed first (its kernels compile then;
    # the denoiser's device and filter are made at the first), then the timed renders go round
    # the sample counts --repeats times, so that a burst of other work on the machine spreads
    # over the points instead of spoiling one. Other processes' CPU time during each timed render
    # (from /proc/stat, less this process's own) is kept: the summary gives its share.
    for spp in spps:
        for name, run in pipelines:
            run(spp, 0)
    samples = {(name, spp): {"times": [], "errs": [], "foreign": []} for name, _ in pipelines for spp in spps}
    waiting = {"budget_s": args.quiet_wait_total, "waited_s": 0.0, "retried": 0}
    for r in range(args.repeats):
        print(f"bench_mitsuba: round {r + 1}/{args.repeats}, load average {os.getloadavg()[0]:.2f}", flush=True)
        for spp in spps:
            for name, run in pipelines:
                # On a shared machine: wait for the others to be idle, render, and render again
                # (the same seed: the same image) when they took more than --max-foreign of the
                # CPUs meanwhile, while the waiting budget lasts; the least disturbed try counts.
                best = None
                for _ in range(20):
                    wait_for_idle(waiting)
                    cpu0, own0 = busy_cpu_seconds(), own_cpu_seconds()
                    t = time.perf_counter()
                    img = run(spp, 1 + r)
                    wall = time.perf_counter() - t
                    foreign = max(0.0, (busy_cpu_seconds() - cpu0) - (own_cpu_seconds() - own0))
                    share = foreign / (wall * (os.cpu_count() or 1))
                    if best is None or share < best[1]:
                        best = (wall, share, img)
                    if share <= args.max_foreign or waiting["waited_s"] >= waiting["budget_s"]:
                        break
                    waiting["retried"] += 1
                wall, share, img = best
                s_ = samples[(name, spp)]
                s_["times"].append(wall)
                s_["foreign"].append(share)
                s_["errs"].append(errors(img[..., :3], truth))
                if r == args.repeats - 1:
                    write_exr(os.path.join(args.out, f"mitsuba-{spp}spp{'-oidn' if name != 'mitsuba' else ''}.exr"), img)
    rows = []
    curves = {name: [] for name, _ in pipelines}
    for name, _ in pipelines:
        for spp in spps:
            s_ = samples[(name, spp)]
            p = {"renderer": name, "spp": spp, "time_s_min": min(s_["times"]),
                 "time_s_median": statistics.median(s_["times"]),
                 "relmse_all": float(np.mean([e[0] for e in s_["errs"]])),
                 "relmse_surfaces": float(np.mean([e[1] for e in s_["errs"]])),
                 "foreign_cpu_median": statistics.median(s_["foreign"]), "foreign_cpu_max": max(s_["foreign"])}
            curves[name].append(p)
            rows.append(p)
            print(f"bench_mitsuba: {name:<13} {spp:>5} spp: {p['time_s_median']:.4f} s (min {p['time_s_min']:.4f}), "
                  f"relMSE {p['relmse_surfaces']:.3e} surfaces, {p['relmse_all']:.3e} all; other processes "
                  f"{p['foreign_cpu_median'] * 100:.0f}% of the CPUs (median; max {p['foreign_cpu_max'] * 100:.0f}%)")
    all_foreign = [f for s_ in samples.values() for f in s_["foreign"]]
    foreign_summary = (statistics.median(all_foreign), max(all_foreign)) if all_foreign else (0.0, 0.0)
    print(f"bench_mitsuba: waited {waiting['waited_s']:.0f} s for other processes to be idle; {waiting['retried']} "
          "renders done again")

    # Control: the first sample count of 16 or more timed again after the sweep; a machine that got
    # busier during the run shows here.
    control = None
    if spps:
        c_spp = next((x for x in spps if x >= 16), spps[-1])
        times = []
        for r in range(args.repeats):
            wait_for_idle(waiting)
            t = time.perf_counter()
            render(ms, c_spp, 1 + r)
            times.append(time.perf_counter() - t)
        first = next(p for p in curves["mitsuba"] if p["spp"] == c_spp)
        control = {"spp": c_spp, "time_s_min": min(times), "time_s_median": statistics.median(times),
                   "first_min": first["time_s_min"], "first_median": first["time_s_median"]}
        print(f"bench_mitsuba: control: {c_spp} spp timed again after the sweep: {control['time_s_median']:.4f} s (min "
              f"{control['time_s_min']:.4f}) against {first['time_s_median']:.4f} s (min {first['time_s_min']:.4f}) "
              f"in the sweep; load average {os.getloadavg()[0]:.2f}")

    csv_path = os.path.join(args.out, "mitsuba.csv")
    with open(csv_path + ".tmp", "w") as f:
        # The size and mode first: `bench --peer` checks them against its own.
        f.write(f"# size {args.width}x{args.height}, mode {args.mode}, truth {args.truth}\n")
        f.write("renderer,spp,time_s_min,time_s_median,relmse_all,relmse_surfaces\n")
        for p in rows:
            f.write(f"{p['renderer']},{p['spp']},{p['time_s_min']:.6f},{p['time_s_median']:.6f},"
                    f"{p['relmse_all']:.6e},{p['relmse_surfaces']:.6e}\n")
    os.replace(csv_path + ".tmp", csv_path)

    lines = ["| renderer | spp | time s (median) | time s (min) | relMSE surfaces | relMSE all | "
             "relMSE x spp (surfaces) | other processes' CPU (median) |",
             "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for p in rows:
        lines.append(f"| {p['renderer']} | {p['spp']} | {p['time_s_median']:.4f} | {p['time_s_min']:.4f} | "
                     f"{p['relmse_surfaces']:.3e} | {p['relmse_all']:.3e} | {p['relmse_surfaces'] * p['spp']:.3f} | "
                     f"{p['foreign_cpu_median'] * 100:.0f}% |")
    eq_lines = []
    for name, pts in curves.items():
        if not pts:
            continue
        spp_at, b1 = first_reach(pts, "spp", args.target)
        t_med, b2 = first_reach(pts, "time_s_median", args.target)
        t_min, _ = first_reach(pts, "time_s_min", args.target)
        words = {"<=": "at most (its first point already reaches it) ", ">": "more than (never reached; its last point) ",
                 "": ""}
        eq_lines.append(f"- {name}: relMSE {args.target} on surfaces at {words[b1]}{spp_at:.1f} spp, "
                        f"{words[b2]}{t_med:.4f} s (median times; {t_min:.4f} s with the minima)")
    print("\n".join(lines))
    print("bench_mitsuba: equal-error points (log-log interpolated):")
    print("\n".join(eq_lines))

    summary = [f"# Mitsuba 3 on {manifest['name']}, {args.width}x{args.height}, mode {args.mode}", "",
               f"- machine: {machine_description()}; Dr.Jit threads {dr.thread_count()}; load average (1 min) "
               f"{load_start:.2f} at the start, {os.getloadavg()[0]:.2f} at the end; "
               f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}",
               f"- Mitsuba {mi.__version__} ({mi.variant()}), Dr.Jit {dr.__version__}, numpy {np.__version__}"
               + ("" if args.no_oidn else f", pyoidn {importlib.metadata.version('pyoidn')}"),
               f"- command: {' '.join(sys.argv)}",
               f"- truth: {args.truth} ({tm.get('sgbounce:reference:spp', '?')} spp, own noise "
               f"{truth_noise.get('surfaces', float('nan')):.3e} surfaces / {truth_noise.get('all', float('nan')):.3e} all)"]
    if converged:
        summary += ["", f"Converged: {converged['renders']} x {converged['spp']} spp against the truth (relMSE):", "",
                    "| region | pixels | one render | noise alone | Mitsuba's own | truth's own | mean of renders | "
                    "noise alone | sum ratio R, G, B |", "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |"]
        for name, r in converged["regions"].items():
            g = lambda k: f"{r[k]:.3e}" if k in r else "n/a"  # noqa: E731
            summary.append(f"| {name} | {r['pixels']} | {g('single')} | {g('expected_single')} | {g('own_noise')} | "
                           f"{g('truth_noise')} | {g('mean_of_renders')} | {g('expected_mean')} | "
                           f"{', '.join(f'{x:.4f}' for x in r['ratio'])} |")
    summary += ["", f"Other processes used {foreign_summary[0] * 100:.0f}% of the CPUs during the median timed render "
                f"(at most {foreign_summary[1] * 100:.0f}%; /proc/stat less this process). Each timed render waited for "
                f"the others to be idle; {waiting['retried']} were rendered again for more than "
                f"{args.max_foreign * 100:.0f}% ({waiting['waited_s']:.0f} s of waiting in all, of a budget of "
                f"{waiting['budget_s']:.0f} s)."]
    if control:
        summary += ["", f"Control: {control['spp']} spp timed again after the sweep: {control['time_s_median']:.4f} s "
                    f"(min {control['time_s_min']:.4f}) against {control['first_median']:.4f} s "
                    f"(min {control['first_min']:.4f}) in the sweep."]
    summary += ["", *lines, "", "Equal-error points:", *eq_lines, ""]
    with open(os.path.join(args.out, "summary.md"), "w") as f:
        f.write("\n".join(summary))
    with open(os.path.join(args.out, "summary.json"), "w") as f:
        json.dump({"rows": rows, "converged": converged, "control": control, "truth_noise": truth_noise, "camera": camera}, f, indent=1)
    print(f"bench_mitsuba: wrote {csv_path}, {os.path.join(args.out, 'summary.md')}")


if __name__ == "__main__":
    try:
        main()
    except InputError as e:
        print(f"bench_mitsuba: {e}", file=sys.stderr)
        sys.exit(2)
