#version 460
// gbuffer: primary visibility, one camera ray per pixel (lib/gbuffer.glsl).
#extension GL_GOOGLE_include_directive : require

#include "lib/gbuffer.glsl"
