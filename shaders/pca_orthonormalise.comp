#version 460
// pca-orthonormalise: the block's orthonormalisation, float64 (bake/pca.h steps 2 and 3f;
// orthonormalise() in bake/pca.cpp): modified Gram-Schmidt, two passes per vector, a vector that
// vanishes after the projections replaced by pca_start_value(seed, stream, i + b (a + 1), .) for
// attempts a = 0, 1, ... (stream 0 for the start block, else the iteration), with the host's tests
// (its norm fell below 1e-10 of what it was, or below 1e-14 of the block's largest, or to zero).
// One work group per dispatch, one dispatch per step, in order: count_a = 0 prepares (mode START
// fills the rows of `vectors` with the start block first; then the block's largest norm goes to the
// state), count_a = i + 1 orthonormalises vector i against vectors 0..i-1 in place and copies it to Q.
// A dispatch per vector because lavapipe ends every loop of a shader invocation once all its loops
// together have run 65,535 iterations (LP_MAX_TGSI_LOOP_ITERATIONS in gallivm): the whole block in one
// dispatch at 16,384 columns would be cut short silently. Every invocation owns the same strided
// entries of every vector, so only the dot products (a fixed-order tree in shared memory) cross them.
#extension GL_GOOGLE_include_directive : require

#include "shared/pca.h"

#define G SGB_PCA_VECTOR_GROUP

layout(local_size_x = G) in;
layout(std430, binding = SGB_PCA_BINDING_A) buffer Vectors { dvec4 vectors[]; };
layout(std430, binding = SGB_PCA_BINDING_B) writeonly buffer Q { dvec4 q[]; };
layout(std430, binding = SGB_PCA_BINDING_STATE) buffer State { double state[]; };
layout(std430, binding = SGB_PCA_BINDING_STATS) buffer Stats { double stats[]; };
layout(push_constant, std430) uniform Params { PcaSmallParams params; };

shared double partial[G];

double group_sum(double v) {
  uint lid = gl_LocalInvocationIndex;
  partial[lid] = v;
  barrier();
  for (uint s = G / 2u; s > 0u; s >>= 1u) {
    if (lid < s) partial[lid] += partial[lid + s];
    barrier();
  }
  double total = partial[0];
  barrier();  // everyone has read partial[0] before the next sum writes it
  return total;
}

uint n4;  // vec4s per vector

double dot_vectors(uint a, uint b) {
  double s = 0.0;
  for (uint t = gl_LocalInvocationIndex; t < n4; t += G) s += dot(vectors[a * n4 + t], vectors[b * n4 + t]);
  return group_sum(s);
}

// pca_start_value() of bake/pca.cpp: lowbias32 (C. Wellons), 24 bits, uniform in [-1, 1).
uint lowbias32(uint x) {
  x ^= x >> 16;
  x *= 0x7feb352du;
  x ^= x >> 15;
  x *= 0x846ca68bu;
  x ^= x >> 16;
  return x;
}
double start_value(uint stream, uint vector, uint column) {
  uint h = lowbias32(column + lowbias32(vector + lowbias32(stream + lowbias32(params.seed))));
  return double(h >> 8) * (1.0 / 8388608.0) - 1.0;
}
void fill(uint i, uint stream, uint vector) {
  for (uint t = gl_LocalInvocationIndex; t < n4; t += G) {
    dvec4 v;
    for (uint c = 0u; c < 4u; ++c) {
      uint j = 4u * t + c;
      v[c] = j < params.real_columns ? start_value(stream, vector, j) : 0.0;
    }
    vectors[i * n4 + t] = v;
  }
}

// False once lavapipe's loop limit was reached (see pca_small.comp).
bool loops_intact() {
  uint passes = 0u;
  for (uint i = 0u; i < 2u + (params.block >> 31); ++i) ++passes;
  return passes == 2u;
}

void prepare() {
  uint b = params.block;
  if (params.mode == SGB_PCA_MODE_START)
    for (uint i = 0u; i < b; ++i) fill(i, 0u, i);
  double scale = 0.0;
  for (uint i = 0u; i < b; ++i) scale = max(scale, sqrt(dot_vectors(i, i)));
  if (gl_LocalInvocationIndex == 0u) {
    state[SGB_PCA_STATE_SCALE] = scale;
    stats[SGB_PCA_STATS_ORTHO_FAILED] = 0.0;
  }
}

void orthonormalise(uint i) {
  uint b = params.block, lid = gl_LocalInvocationIndex;
  uint stream = params.mode == SGB_PCA_MODE_START ? 0u : params.iteration;
  double scale = state[SGB_PCA_STATE_SCALE];
  bool fresh = false, done = false;
  for (uint attempt = 0u; attempt <= 8u && !done; ++attempt) {
    double norm_before = sqrt(dot_vectors(i, i));
    for (int pass = 0; pass < 2; ++pass)
      for (uint p = 0u; p < i; ++p) {
        double h = dot_vectors(p, i);
        for (uint t = lid; t < n4; t += G) vectors[i * n4 + t] -= h * vectors[p * n4 + t];
      }
    double norm_after = sqrt(dot_vectors(i, i));
    bool vanished = !(norm_after > 1e-10LF * norm_before) || (!fresh && !(norm_after > 1e-14LF * scale));
    if (!vanished) {
      double inv = 1.0 / norm_after;
      for (uint t = lid; t < n4; t += G) {
        dvec4 v = vectors[i * n4 + t] * inv;
        vectors[i * n4 + t] = v;
        q[i * n4 + t] = v;
      }
      done = true;
    } else if (attempt == 8u) {
      if (lid == 0u) stats[SGB_PCA_STATS_ORTHO_FAILED] = double(1u + i);
      return;
    } else {
      fill(i, stream, i + b * (attempt + 1u));
      fresh = true;
    }
  }
}

void run() {
  if (params.count_a == 0u)
    prepare();
  else if (stats[SGB_PCA_STATS_ORTHO_FAILED] == 0.0)  // after a failure the block is not orthonormal
    orthonormalise(params.count_a - 1u);
}

void main() {
  n4 = params.columns / 4u;
  run();
  if (!loops_intact() && gl_LocalInvocationIndex == 0u)
    stats[SGB_PCA_STATS_ORTHO_FAILED] = double(max(params.count_a, 1u));
}
