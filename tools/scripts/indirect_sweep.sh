#!/bin/sh
# Issue 7's error table: the indirect gather against the reference tracer's converged one-bounce
# indirect image (and direct + indirect against the converged combined image) on the paper scene,
# 256x192, its camera, under the three shipped maps; N_s 4, 16, 64, 256 for the gather with the
# fallback, in paper mode and with every sample traced. Surfaces only (the reference's coverage
# as the mask). Writes <out>/indirect-sweep.csv and prints it.
# Usage: tools/scripts/indirect_sweep.sh [out_dir]   (default out/indirect-sweep; needs build/bin)
# The truths (2048 spp) are rendered once into <out> (about 15 s each on two cores); the scene's
# bake comes from the bake cache (baked on first use).
set -eu
out=${1:-out/indirect-sweep}
bin=build/bin
mkdir -p "$out"
csv="$out/indirect-sweep.csv"
echo "map,image,variant,samples,relmse,mean_rel_error" > "$csv"
metric() {  # test truth -> "relMSE,mean relative error" on the truth's covered pixels
  "$bin/compare" "$1" "$2" --mask "$2" --mask-channel coverage | awk '$1 == "total" { printf "%s,%s", $3, $4 }'
}
for map in rooitou_park_1k kloofendal_overcast_1k st_fagans_interior_1k; do
  common="--scene scenes/paper.json --environment scenes/$map.hdr --width 256 --height 192"
  for mode in indirect combined; do
    truth="$out/truth_${mode}_$map.exr"
    [ -f "$truth" ] || "$bin/reference" $common --mode $mode --spp 2048 --out "$truth" > /dev/null
  done
  for n in 4 16 64 256; do
    for variant in fallback paper traced; do
      case $variant in fallback) flags="";; paper) flags="--fallback off";; traced) flags="--trace-all";; esac
      image="$out/${map}_${variant}_$n.exr"
      "$bin/render" $common --mode indirect --samples $n $flags --out "$image" > /dev/null
      echo "$map,indirect,$variant,$n,$(metric "$image" "$out/truth_indirect_$map.exr")" >> "$csv"
    done
  done
  image="$out/${map}_combined_16.exr"
  "$bin/render" $common --mode combined --samples 16 --out "$image" > /dev/null
  echo "$map,combined,fallback,16,$(metric "$image" "$out/truth_combined_$map.exr")" >> "$csv"
done
cat "$csv"
