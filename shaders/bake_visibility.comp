#version 460
// bake-visibility: per-vertex SSDF at the visibility resolution R_v from the R x R distance maps
// (issue 5, item 3; METHOD.md section 3.5; the host twin is bake/visibility.h's BoundarySsdf, the
// steps are in shared/bake_visibility.h). One work group per map row. The texel directions are
// computed here with the host's formula; the dot products are `precise`, so on lavapipe the
// SSDF equals the host's bit for bit (tests/gpu/bake_visibility_test.cpp).
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require

#include "lib/bake_visibility.glsl"
