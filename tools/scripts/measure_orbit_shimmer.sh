#!/usr/bin/env bash
# Frame-to-frame change of an orbit sequence against the reference's (issue 24): renders
# scenes/paper_orbit.json frames 1-24 at 256x192 (combined) with `--aa off` and with the defaults,
# then the reference (box filter, SPP spp, default 512) at each frame's camera and map rotation,
# read from our frames' headers; prints, per sequence, the mean relMSE, mean relative difference
# and RMSE between consecutive frames on the pixels the reference covers, and the mean relMSE of
# each frame against the reference. About 5 minutes on two cores. Needs build/bin (setup.sh),
# oiiotool and python3. Output under OUT (default out/orbit).
set -euo pipefail
cd "$(dirname "$0")/../.."
B=build/bin
O=${OUT:-out/orbit}
SPP=${SPP:-512}
mkdir -p "$O/off" "$O/ad" "$O/ref"
$B/render --scene scenes/paper_orbit.json --frames 1-24 --width 256 --height 192 --aa off --no-aovs \
  --out "$O/off/f_####.exr" > "$O/off.log"
$B/render --scene scenes/paper_orbit.json --frames 1-24 --width 256 --height 192 --no-aovs \
  --out "$O/ad/f_####.exr" > "$O/ad.log"
for f in $(seq 1 24); do
  fr=$(printf %04d "$f")
  [ -f "$O/ref/f_$fr.exr" ] && continue
  oiiotool --info -v "$O/ad/f_$fr.exr" | grep "sgbounce:settings" | sed 's/^[^"]*"//; s/"$//' > "$O/ref/s_$fr.json"
  python3 - "$O/ref/s_$fr.json" "$O/ref/m_$fr.json" <<'PY'
import json, os, sys
s = json.load(open(sys.argv[1]))
m = {"name": "orbit", "gltf": os.path.abspath(s["gltf"]),
     "environment": {"file": os.path.abspath(s["environment"]), "rotation_deg": s["env_rotation_deg"],
                     "intensity": s["env_intensity"]},
     "camera": {"eye": s["eye"], "target": s["target"], "up": s["up"], "yfov_deg": s["yfov_deg"]},
     "render": {"width": s["width"], "height": s["height"]}}
json.dump(m, open(sys.argv[2], "w"))
PY
  $B/reference --scene "$O/ref/m_$fr.json" --mode combined --spp "$SPP" --out "$O/ref/f_$fr.exr" > "$O/ref/f_$fr.log"
done
python3 - "$O" <<'PY'
import json, subprocess, sys
O = sys.argv[1]
def compare(a, b, mask):
    subprocess.run(["build/bin/compare", a, b, "--mask", mask, "--mask-channel", "coverage", "--json", f"{O}/c.json"],
                   stdout=subprocess.DEVNULL, check=True)
    t = json.load(open(f"{O}/c.json"))["total"]
    return t["rel_mse"], t["mean_rel_error"], t["rmse"]
for seq in ("off", "ad", "ref"):
    d = [compare(f"{O}/{seq}/f_{f + 1:04d}.exr", f"{O}/{seq}/f_{f:04d}.exr", f"{O}/ref/f_{f:04d}.exr") for f in range(1, 24)]
    e = [compare(f"{O}/{seq}/f_{f:04d}.exr", f"{O}/ref/f_{f:04d}.exr", f"{O}/ref/f_{f:04d}.exr") for f in range(1, 25)]
    mean = lambda v: sum(v) / len(v)
    print(f"{seq}: consecutive frames: relMSE {mean([x[0] for x in d]):.5f}, mean relative difference "
          f"{mean([x[1] for x in d]):.4f}, RMSE {mean([x[2] for x in d]):.5f}; against the reference: relMSE "
          f"{mean([x[0] for x in e]):.5f}")
PY
