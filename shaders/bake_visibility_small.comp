#version 460
// bake-visibility for R_v <= 32 (4 texels per invocation instead of 16, so a 32 x 32 map keeps no
// idle query slots; chosen by bake/device_visibility.cpp). Otherwise as bake_visibility.comp:
// per-vertex SSDF at the visibility resolution R_v from the R x R distance maps
// (issue 5, item 3; METHOD.md section 3.5; the host twin is bake/visibility.h's BoundarySsdf, the
// steps are in shared/bake_visibility.h). One work group per map row. The texel directions are
// computed here with the host's formula; the dot products are `precise`, so on lavapipe the
// SSDF equals the host's bit for bit (tests/gpu/bake_visibility_test.cpp).
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require

#define SGB_BAKE_VISIBILITY_QUERIES SGB_BAKE_VISIBILITY_SMALL_QUERIES
#include "shared/bake_visibility.h"
#include "lib/bake_visibility.glsl"
