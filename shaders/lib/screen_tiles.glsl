#ifndef SGB_LIB_SCREEN_TILES_GLSL
#define SGB_LIB_SCREEN_TILES_GLSL
// The pixel of this invocation in a dispatch over screen tiles (passes/screen_tiles.h): work group
// (i, j), of group_size invocations, covers tile (tile.x + i, tile.y + j), one invocation per pixel.
// (The group size is an argument: gl_WorkGroupSize is (1, 1, 1) before a shader's local_size
// layout, and this file is included above it.)
ivec2 sgb_tile_pixel(uvec2 tile, uvec2 group_size) {
  return ivec2((gl_WorkGroupID.xy + tile) * group_size + gl_LocalInvocationID.xy);
}

#endif
