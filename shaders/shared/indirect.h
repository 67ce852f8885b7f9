#ifndef SGB_SHARED_INDIRECT_H
#define SGB_SHARED_INDIRECT_H
// Layout of the indirect gather pass (issue 7, paper eq. 4 and 5; METHOD.md section 1):
// "indirect-gather" (shaders/indirect_gather.comp): per pixel that shows geometry, N_s directions
// s_k cosine-weighted around the shading normal (or uniform, the paper's choice), stratified: a
// Hammersley set on the square shifted by a random offset per pixel, mapped by the concentric map
// (whose equal-area texel then needs no inverse trigonometry) (glossy materials: half of them from the BRDF's SG
// lobe by vMF sampling, weighted by the mixture's pdf; L0 at x_k stays its diffuse radiance); each one's hit distance l from the bake's PCA
// distance maps of the pixel's triangle (fast variant: the three vertices' coefficients
// interpolated with the barycentrics, one reconstruction in the frame of the interpolated vertex
// normal, nearest texel); the hit x_k = x + l s_k projected to the screen; where the G-buffer there
// agrees with x_k (position within a tolerance) and faces x, its stored direct diffuse radiance
// is L0 (paper's screen-space lookup). With SGB_INDIRECT_FLAG_EXACT the exact variant instead
// reconstructs each vertex's map in that vertex's own frame (three reconstructions per sample)
// and interpolates the encoded values (y = s / (s + d), 0 for a miss: no jump between a far hit
// and a miss) before decoding; a vertex whose hemisphere does not hold the direction is left out
// and the others' weights renormalised. Weight of a sample: f(s_k, v) cos / p = pi f with the glTF
// rough BRDF (diffuse (1 - F) base / pi plus the exact GGX D V F). Escaping samples add nothing.
// Failed lookups add nothing in paper mode; with the fallback they are traced through the BVH and
// the hit is shaded in object space by its vertices' shadowed diffuse irradiance (vertex-visibility,
// interpolated) times its albedo.
#include "shared/camera.h"
#include "shared/common.h"

#define SGB_INDIRECT_GROUP_X 8
#define SGB_INDIRECT_GROUP_Y 8

#define SGB_INDIRECT_BINDING_VERTICES 0     // SceneVertex[], read
#define SGB_INDIRECT_BINDING_TRIANGLES 1    // SceneTriangle[], read
#define SGB_INDIRECT_BINDING_MATERIALS 2    // SceneMaterial[], read
// Binding 3 (the maps' mean) is gone: the mean is in the rows.
// A texel's row (frame/distance_rows.h; RGBA32UI texels): its N_D basis values (the eigenvectors'
// values there, padded with zeros to a multiple of 8) as signed bytes, four to a word, the lowest
// first, in units of the row's scale; then the maps' mean there (float bits), the scale (float
// bits), zero words up to a multiple of 4. One sample reads one row: 64 bytes at N_D 48.
#define SGB_INDIRECT_BINDING_ROWS 4
#define SGB_INDIRECT_BINDING_COEFFS 5       // half[V][N_D padded to a multiple of 8], RGBA32UI texels of 8 halves
#define SGB_INDIRECT_BINDING_POSITION 6     // gbuffer-position, read
#define SGB_INDIRECT_BINDING_NORMAL 7       // gbuffer-normal, read
#define SGB_INDIRECT_BINDING_GEOMETRIC 8    // gbuffer-geometric, read
#define SGB_INDIRECT_BINDING_BARY 9         // gbuffer-barycentrics, read
#define SGB_INDIRECT_BINDING_LOOKUP 10      // sg-direct's lookup image (rgba32ui, layout: shared/sg_direct.h), read
#define SGB_INDIRECT_BINDING_DIRECT 11      // direct-radiance (total direct, background included), read
#define SGB_INDIRECT_BINDING_INDIRECT 12    // rgba32f: indirect radiance (rgb), a: share of samples that found no screen hit, written
#define SGB_INDIRECT_BINDING_COMBINED 13    // rgba32f: direct + indirect, written
#define SGB_INDIRECT_BINDING_IRRADIANCE 14  // vec4[V] from vertex-visibility: shadowed diffuse irradiance (fallback shading)
#define SGB_INDIRECT_BINDING_NODES 15       // usamplerBuffer, BVH nodes (fallback and traced variant)
#define SGB_INDIRECT_BINDING_BVH_TRIS 16    // samplerBuffer, BVH triangles
// The glossy variant (SGB_INDIRECT_FLAG_GLOSSY) re-evaluates a glossy hit's SG specular light for the
// direction x_k -> x with these (the frame's light lobes and sg-direct's stored lobe parameters):
#define SGB_INDIRECT_BINDING_LOBES 17       // uniform buffer: SgLightLobe[SGB_MAX_LIGHT_LOBES], sharpest first
#define SGB_INDIRECT_BINDING_TABLE 18       // RG32F texel buffer: vertex-visibility's table (y: SSDF at the lobe axis)
#define SGB_INDIRECT_BINDING_SPEC_LOBE 19   // direct-spec-lobe (xyz normal, w: NDF sharpness; 0: not glossy), read
#define SGB_INDIRECT_BINDING_SPEC_COLOR 20  // direct-spec-color (rgb F0, a: NDF amplitude), read

// Specialization constants (constant_id): the variant is compiled, not branched on, because
// lavapipe runs both sides of a branch whenever its 8 lanes disagree.
#define SGB_INDIRECT_SPEC_OCTETS 0  // uint: N_D / 8 rounded up (a vertex's coefficients: that many uvec4s of 8 halves;
                                    // a texel's row: 2 words per octet, then the mean and the scale)
#define SGB_INDIRECT_SPEC_FLAGS 1  // uint: SGB_INDIRECT_FLAG_*

#define SGB_INDIRECT_FLAG_FALLBACK 1u     // samples whose screen lookup fails are traced and shaded in object space
#define SGB_INDIRECT_FLAG_TRACE_ALL 2u    // every sample's hit from the BVH instead of the distance maps (the check's variant)
#define SGB_INDIRECT_FLAG_EXACT 4u        // exact variant: each vertex's map reconstructed in its own frame, the three
                                          // encoded values interpolated with the barycentrics, then decoded
#define SGB_INDIRECT_FLAG_COSINE_ONLY 8u  // glossy materials too sample the cosine only (a check of the mixture)
#define SGB_INDIRECT_FLAG_GLOSSY 16u      // the scene has glossy materials (else their sampling code is compiled out)
#define SGB_INDIRECT_FLAG_UNIFORM 32u     // uniform instead of cosine-weighted hemisphere sampling (the paper's choice)
#define SGB_INDIRECT_FLAG_DEFERRED 64u    // with FALLBACK: the samples the screen lacks are queued for the
                                          // indirect-fallback pass instead of traced in place (below)
#define SGB_INDIRECT_FLAG_BACKGROUND 256u     // the tiles outside the geometry's screen rectangle
                                              // (IndirectParams::geometry_tiles): only what a pixel
                                              // without geometry gets (combined = direct, indirect 0)
#define SGB_INDIRECT_FLAG_COMBINED_ONLY 128u  // not deferred: only the combined image is stored (nothing reads the
                                              // indirect one; each image store costs ~4 ms at 512x512 on lavapipe)

// The deferred fallback (N_s <= 32): indirect-gather appends each sample its screen lookup missed
// to a queue (uvec4: pixel << 5 | k, the direction octahedral-encoded as two snorm16, the sample's
// throughput f cos / (p N_s) as three halves) and sets bit k of the pixel's mask; it writes the
// screen's part of the indirect light to indirect-partial. indirect-fallback traces the queue, all
// lanes busy (traced in place, a lane that needs a ray keeps the 7 others of its group idle), and
// writes each sample's radiance times its throughput to slot pixel * N_s + k; indirect-resolve adds
// a pixel's slots in k order to its partial light: the result does not depend on the queue's order.
#define SGB_INDIRECT_MAX_DEFERRED_SAMPLES 32u
#define SGB_INDIRECT_BINDING_QUEUE 21       // gather: IndirectQueue, written (count by atomicAdd)
#define SGB_INDIRECT_BINDING_MASK 22        // gather: r32ui, bit k set = sample k queued, written
#define SGB_INDIRECT_BINDING_SCREEN_GEOMETRIC 23  // the screen's gbuffer-geometric (the base frame's), read at x_k's pixel
#define SGB_INDIRECT_BINDING_SCREEN_BARY 24       // the screen's gbuffer-barycentrics, read at x_k's pixel
#define SGB_INDIRECT_QUEUE_HEADER_UVEC4 1   // the queue's first uvec4: x count

// indirect-fallback bindings (push constants IndirectParams, specialization as the gather's)
#define SGB_INDIRECT_FALLBACK_GROUP 64
#define SGB_INDIRECT_FALLBACK_BINDING_QUEUE 0       // IndirectQueue, read
#define SGB_INDIRECT_FALLBACK_BINDING_SLOTS 1       // vec4[W H N_s]: radiance times throughput of queued samples, written
#define SGB_INDIRECT_FALLBACK_BINDING_POSITION 2    // gbuffer-position, read
#define SGB_INDIRECT_FALLBACK_BINDING_GEOMETRIC 3   // gbuffer-geometric, read
#define SGB_INDIRECT_FALLBACK_BINDING_VERTICES 4    // as the gather's
#define SGB_INDIRECT_FALLBACK_BINDING_TRIANGLES 5
#define SGB_INDIRECT_FALLBACK_BINDING_MATERIALS 6
#define SGB_INDIRECT_FALLBACK_BINDING_IRRADIANCE 7
#define SGB_INDIRECT_FALLBACK_BINDING_NODES 8
#define SGB_INDIRECT_FALLBACK_BINDING_BVH_TRIS 9
#define SGB_INDIRECT_FALLBACK_BINDING_LOBES 10
#define SGB_INDIRECT_FALLBACK_BINDING_TABLE 11

// indirect-resolve bindings (push constants IndirectParams)
#define SGB_INDIRECT_RESOLVE_BINDING_PARTIAL 0    // indirect-partial, read
#define SGB_INDIRECT_RESOLVE_BINDING_MASK 1       // the gather's mask, read
#define SGB_INDIRECT_RESOLVE_BINDING_SLOTS 2      // indirect-fallback's slots, read
#define SGB_INDIRECT_RESOLVE_BINDING_DIRECT 3     // direct-radiance, read
#define SGB_INDIRECT_RESOLVE_BINDING_INDIRECT 4   // indirect-radiance, written
#define SGB_INDIRECT_RESOLVE_BINDING_COMBINED 5   // combined-radiance, written


SGB_GPU_BEGIN
struct IndirectParams {
  CameraRays camera;
  uint width;
  uint height;
  uint samples;            // N_s
  uint pad_terms;          // (N_D is the specialization constant SGB_INDIRECT_SPEC_OCTETS)
  uint resolution;         // R of the distance maps
  float distance_scale;    // s of the encoding y = s / (s + d)
  float miss_below;        // encoded values at or below this are misses (sgb_miss_threshold)
  uint seed;
  float depth_tolerance;   // relative: a screen hit must lie within this fraction of l of x_k
  float rotation_cos;      // the environment's rotation (EnvironmentLookup's), for the light lobes' axes
  float rotation_sin;
  float env_intensity;     // scales the vertex irradiance (the fallback's) and the re-evaluated specular light
  uint lobe_count;         // K (glossy variant)
  uint tile_x;             // this dispatch's first tile (SGB_INDIRECT_GROUP_X x _Y pixels): work group
  uint tile_y;             //   (i, j) covers tile (tile_x + i, tile_y + j)
  // The screen the lookups read is width x screen_height (the camera's sub-pixel offset in
  // camera.right.w / up.w); the pixels shaded are width x height: the same, or the antialiasing
  // stack's (shared/antialias.h).
  uint screen_height;
};
SGB_GPU_END
SGB_CHECK_SIZE(sgb::gpu::IndirectParams, 128)

#endif
