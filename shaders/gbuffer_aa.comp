#version 460
// gbuffer-aa: the antialiasing sub-samples' primary visibility, stacked in layers
// (lib/gbuffer.glsl, shared/antialias.h).
#extension GL_GOOGLE_include_directive : require

#define SGB_GBUFFER_AA 1
#include "lib/gbuffer.glsl"
