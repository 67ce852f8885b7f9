#ifndef SGB_SHARED_ANTIALIAS_H
#define SGB_SHARED_ANTIALIAS_H
// Layouts of antialiasing (issue 24; engine/passes/antialias_pass.h). A frame's base sample per
// pixel is the ordinary frame (G-buffer, direct, indirect) at one sub-pixel offset. Then:
// "aa-classify" (shaders/aa_classify.comp): per 8x8 tile of the base G-buffer, how many sub-samples
//   its pixels get: all S where some pixel differs from a neighbour (hit against miss, another
//   material, a normal turned by more than the threshold, a neighbour off the pixel's plane, a
//   direct-light contrast above the threshold: silhouettes, creases, shadow edges), else 1.
//   Tile granularity: a work group is the unit a device pays for, whatever its lanes do.
// The sub-samples 1 .. S-1 of every pixel are stacked below each other ("layers": layer k holds
//   sub-sample k + 1 of every pixel, rows [k H, (k + 1) H) of images W x (L H)), and the frame's
//   per-pixel passes run once over the stack: "gbuffer-aa" traces the layer's camera rays (its
//   sub-pixel offset from the pattern, core/pixel_samples.h / lib/pixel_samples.glsl) in tiles
//   that need it and marks the others' G-buffer SGB_AA_SKIPPED; sun-shadow, sg-direct and the
//   gather skip marked tiles; the gather reads the base frame's screen (its lookup) for x_k.
// "aa-accumulate" (shaders/aa_accumulate.comp): a pixel's mean over its sub-samples (box filter)
//   and its sub-sample count (the aaSamples AOV); optionally plus an addend (the base sample's
//   indirect light, which the sub-samples reuse).
#include "shared/common.h"

#define SGB_AA_GROUP_X 8  // = kScreenTile: one work group per screen tile
#define SGB_AA_GROUP_Y 8
#define SGB_AA_MAX_SAMPLES 64u  // --pixel-samples S at most
// g_geometric.w (a triangle id) in every pixel of a stacked tile that gbuffer-aa skipped.
#define SGB_AA_SKIPPED 0xFFFFFFFEu

// aa-classify
#define SGB_AA_CLASSIFY_BINDING_POSITION 0   // base gbuffer-position, read
#define SGB_AA_CLASSIFY_BINDING_NORMAL 1     // base gbuffer-normal, read
#define SGB_AA_CLASSIFY_BINDING_GEOMETRIC 2  // base gbuffer-geometric, read
#define SGB_AA_CLASSIFY_BINDING_DIRECT 3     // base direct radiance (background included), read
#define SGB_AA_CLASSIFY_BINDING_TILES 4      // r32ui, tiles_x x tiles_y: a tile's sub-sample count, written

// aa-accumulate
#define SGB_AA_ACCUMULATE_BINDING_SUM 0      // rgba32f W x H: the running sum (the base frame's radiance first), read
#define SGB_AA_ACCUMULATE_BINDING_LAYERS 1   // rgba32f W x (L H): the stacked sub-samples' radiance, read
#define SGB_AA_ACCUMULATE_BINDING_TILES 2    // aa-tiles, read
#define SGB_AA_ACCUMULATE_BINDING_OUT 3      // rgba32f W x H: the new sum, or (last) the mean, written
#define SGB_AA_ACCUMULATE_BINDING_COUNT 4    // r32f W x H: the pixel's sub-sample count (last only), written
#define SGB_AA_ACCUMULATE_BINDING_ADDEND 5   // rgba32f W x H: added to the mean (last, add only), read

SGB_GPU_BEGIN
struct AaClassifyParams {
  uint width;
  uint height;
  uint samples;              // S: what a tile that needs antialiasing gets
  uint uniform_samples;      // 1: every tile gets S (--aa uniform)
  float normal_cos;          // neighbours' shading normals with a smaller cosine differ
  float plane_distance;      // a neighbour further off the pixel's tangent plane than this times its depth differs
  float contrast;            // |L_a - L_b| > contrast * (L_a + L_b) / 2 + 1e-3 (direct luminance) differs
  uint pad0;
};

struct AaAccumulateParams {
  uint width;
  uint height;
  uint first_layer;  // the stack's layer 0 holds sub-sample first_layer + 1
  uint layers;       // L
  uint last;         // 1: divide by the count and write it
  uint add;          // 1 (last only): out = mean_weight * mean + addend (rgb; the mean's alpha)
  float mean_weight;
  uint pad0;
};
SGB_GPU_END
SGB_CHECK_SIZE(sgb::gpu::AaClassifyParams, 32)
SGB_CHECK_SIZE(sgb::gpu::AaAccumulateParams, 32)

#endif
