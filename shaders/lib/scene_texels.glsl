#ifndef SGB_LIB_SCENE_TEXELS_GLSL
#define SGB_LIB_SCENE_TEXELS_GLSL
// The scene's vertices, triangles and materials read through uniform texel buffer views
// (passes/scene_buffers.h): on lavapipe a storage-buffer load whose address differs between the 8
// lanes is compiled to a loop of scalar loads, a texel fetch to one vector gather. Needs
// shared/gbuffer.h (SceneMaterial).

vec3 scene_vertex_position(samplerBuffer vertices, uint i) { return texelFetch(vertices, int(2u * i)).xyz; }
vec3 scene_vertex_normal(samplerBuffer vertices, uint i) { return texelFetch(vertices, int(2u * i + 1u)).xyz; }
// xyz: vertex indices, w: material index.
uvec4 scene_triangle(usamplerBuffer triangles, uint i) { return texelFetch(triangles, int(i)); }
SceneMaterial scene_material(samplerBuffer materials, uint i) {
  return SceneMaterial(texelFetch(materials, int(2u * i)), texelFetch(materials, int(2u * i + 1u)));
}

#endif
