#ifndef SGB_SHARED_ANTIALIAS_H
#define SGB_SHARED_ANTIALIAS_H
// Layouts of antialiasing (issue 24; engine/passes/antialias_pass.h). A frame's base sample per
// pixel is the ordinary frame (G-buffer, direct, indirect) at one sub-pixel offset. Then:
// "aa-classify" (shaders/aa_classify.comp): per pixel of the base G-buffer, how many sub-samples it
//   gets: S where it differs from one of its four neighbours (hit against miss, another material,
//   a normal turned by more than the threshold, a neighbour off the pixel's plane, a direct-light
//   contrast above the threshold: silhouettes, creases, shadow edges), else 1; and its rank among
//   its 8x8 tile's pixels that get S (in invocation order), and each tile's count of them.
// "aa-scan" (aa_scan.comp, one work group): the tiles' exclusive prefix sums (tiles in row-major
//   order) and the total: the list's length.
// "aa-scatter" (aa_scatter.comp): the list of the pixels that get S, compacted: entry
//   offset(tile) + rank is the pixel (x | y << 16) at (e mod W, e / W) of a W x pitch image, the
//   entries from the total on SGB_AA_NO_PIXEL. The order depends only on the classification, so
//   the frame is deterministic. Compacted because a device pays per work group (lavapipe per 8
//   lanes), whatever its lanes do: the edge pixels scattered over a tile would cost the whole tile.
// The sub-samples 1 .. S-1 of the listed pixels are stacked below each other ("layers": layer k
//   holds sub-sample k + 1 of every entry, rows [k pitch, (k + 1) pitch) of images W x (L pitch),
//   entry e at (e mod W, k pitch + e / W)), and the frame's per-pixel passes run once over the
//   stack: "gbuffer-aa" traces the entry's camera ray (its sub-pixel offset from the pattern,
//   core/pixel_samples.h / lib/pixel_samples.glsl) and marks the slots past the list
//   SGB_AA_SKIPPED; sun-shadow, sg-direct and the gather skip marked slots (whole tiles past the
//   list's end); the gather reads the base frame's screen (its lookup) for x_k and seeds its
//   sequence with the entry's uncompacted position (g_bary.w: (k pitch + y) W + x + 1), so a
//   pixel's sub-sample gathers the same samples whichever other pixels are listed.
// "aa-accumulate" (shaders/aa_accumulate.comp): a pixel's mean over its sub-samples (box filter)
//   and its sub-sample count (the aaSamples AOV); optionally plus an addend (the base sample's
//   indirect light, which the sub-samples reuse).
#include "shared/common.h"

#define SGB_AA_GROUP_X 8  // = kScreenTile: one work group per screen tile
#define SGB_AA_GROUP_Y 8
#define SGB_AA_MAX_SAMPLES 64u  // --pixel-samples S at most
// g_geometric.w (a triangle id) in every slot of the stack that gbuffer-aa skipped.
#define SGB_AA_SKIPPED 0xFFFFFFFEu
// A list slot past the list's end.
#define SGB_AA_NO_PIXEL 0xFFFFFFFFu

// aa-classify
#define SGB_AA_CLASSIFY_BINDING_POSITION 0   // base gbuffer-position, read
#define SGB_AA_CLASSIFY_BINDING_NORMAL 1     // base gbuffer-normal, read
#define SGB_AA_CLASSIFY_BINDING_GEOMETRIC 2  // base gbuffer-geometric, read
#define SGB_AA_CLASSIFY_BINDING_DIRECT 3     // base direct radiance (background included), read
#define SGB_AA_CLASSIFY_BINDING_TILES 4      // r32ui, tiles_x x tiles_y: how many of the tile's pixels get S, written
#define SGB_AA_CLASSIFY_BINDING_PIXELS 5     // r32ui W x H: bits 0-7 the pixel's count (S or 1), bits 8-15 its rank, written

// aa-scan
#define SGB_AA_SCAN_BINDING_TILES 0          // aa-classify's tile counts, read
#define SGB_AA_SCAN_BINDING_OFFSETS 1        // r32ui tiles_x x (tiles_y + 1): exclusive prefix sums; (0, tiles_y): the total, written

// aa-scatter
#define SGB_AA_SCATTER_BINDING_PIXELS 0      // aa-classify's pixels, read
#define SGB_AA_SCATTER_BINDING_OFFSETS 1     // aa-scan's offsets, read
#define SGB_AA_SCATTER_BINDING_LIST 2        // r32ui W x pitch: the list, written

// aa-accumulate
#define SGB_AA_ACCUMULATE_BINDING_SUM 0      // rgba32f W x H: the running sum (the base frame's radiance first), read
#define SGB_AA_ACCUMULATE_BINDING_LAYERS 1   // rgba32f W x (L H): the stacked sub-samples' radiance, read
#define SGB_AA_ACCUMULATE_BINDING_PIXELS 2   // aa-classify's pixels, read
#define SGB_AA_ACCUMULATE_BINDING_OUT 3      // rgba32f W x H: the new sum, or (last) the mean, written
#define SGB_AA_ACCUMULATE_BINDING_COUNT 4    // r32f W x H: the pixel's sub-sample count (last only), written
#define SGB_AA_ACCUMULATE_BINDING_ADDEND 5   // rgba32f W x H: added to the mean (last, add only), read
#define SGB_AA_ACCUMULATE_BINDING_OFFSETS 6  // aa-scan's offsets, read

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

struct AaScanParams {
  uint tiles_x;
  uint tiles_y;
  uint pad0;
  uint pad1;
};

struct AaScatterParams {
  uint width;
  uint height;
  uint pitch;    // rows of the list image (the stack's layer pitch)
  uint tiles_x;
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
SGB_CHECK_SIZE(sgb::gpu::AaScanParams, 16)
SGB_CHECK_SIZE(sgb::gpu::AaScatterParams, 16)

#endif
