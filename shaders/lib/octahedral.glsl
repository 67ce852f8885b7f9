#ifndef SGB_LIB_OCTAHEDRAL_GLSL
#define SGB_LIB_OCTAHEDRAL_GLSL
// Octahedral encoding of a unit vector into [-1, 1]^2. Stored as two snorm16 (packSnorm2x16) it
// keeps about 5e-5 rad: the deferred fallback's queued directions and sg-direct's lookup normals.
vec2 sgb_oct_sign(vec2 v) { return vec2(v.x >= 0.0 ? 1.0 : -1.0, v.y >= 0.0 ? 1.0 : -1.0); }
vec2 sgb_oct_encode(vec3 v) {
  vec2 p = v.xy / (abs(v.x) + abs(v.y) + abs(v.z));
  return v.z >= 0.0 ? p : (1.0 - abs(p.yx)) * sgb_oct_sign(p);
}
vec3 sgb_oct_decode(vec2 e) {
  vec3 v = vec3(e, 1.0 - abs(e.x) - abs(e.y));
  if (v.z < 0.0) v.xy = (1.0 - abs(v.yx)) * sgb_oct_sign(v.xy);
  return normalize(v);
}

#endif
