#version 460
// pca-small: the PCA's small dense steps in one work group, float64 (bake/pca.h steps 3b-3d).
//   mode RITZ:  A = H symmetrised (from pca-gram: Q Y^T / rows), A = V diag(theta) V^T by cyclic Jacobi
//               as symmetric_eigen() in bake/pca.cpp (same sweeps, rotations, dropping rule and stable
//               descending sort); the sorted eigenvectors go to the state's VS rows for pca-ritz, theta
//               to the state (by iteration parity) and the stats, with the nonzero count, the largest
//               relative eigenvalue change against the previous iteration and, on the first, the total
//               variance.
//   mode ANGLE: when this and the previous iteration have the same nonzero count n > 0, the largest
//               eigenvalue of R R^T (n x n, from pca-gram) by the same Jacobi: sin^2 of the largest
//               principal angle between the top-n subspaces (subspace_angle() in bake/pca.cpp).
// The Jacobi runs every rotation in the same order as the host: the invocations split the rows that a
// rotation updates, each reading its rows before a barrier and writing them after it (no row is
// written by two invocations, and none is read after another wrote it), so the arithmetic is the host's.
#extension GL_GOOGLE_include_directive : require

#include "shared/pca.h"

#define G SGB_PCA_SMALL_GROUP
#define ROWS_PER_INVOCATION (SGB_PCA_MAX_BLOCK / SGB_PCA_SMALL_GROUP)

layout(local_size_x = G) in;
layout(std430, binding = SGB_PCA_BINDING_D) readonly buffer Variance { double variance[]; };
layout(std430, binding = SGB_PCA_BINDING_STATE) coherent buffer State { double state[]; };
layout(std430, binding = SGB_PCA_BINDING_STATS) writeonly buffer Stats { double stats[]; };
layout(push_constant, std430) uniform Params { PcaSmallParams params; };

shared double shared_off;

// Every invocation's writes to the state visible to every other, and all at this point.
void sync() {
  memoryBarrierBuffer();
  memoryBarrierShared();
  barrier();
}

#define A(r, c) state[SGB_PCA_STATE_A + (r) * n + (c)]
#define V(r, c) state[SGB_PCA_STATE_V + (r) * n + (c)]

double off_diagonal(uint n) {
  if (gl_LocalInvocationIndex == 0u) {
    double off = 0.0;
    for (uint p = 0u; p < n; ++p)
      for (uint q = p + 1u; q < n; ++q) off += abs(A(p, q));
    shared_off = off;
  }
  sync();
  double off = shared_off;
  sync();
  return off;
}

// False once lavapipe's loop limit was reached (65,535 iterations of all loops of an invocation; from
// then on every loop ends after one pass, so a cut-short Jacobi would look converged): a loop of two
// passes that the compiler cannot unroll.
bool loops_intact() {
  uint passes = 0u;
  for (uint i = 0u; i < 2u + (params.block >> 31); ++i) ++passes;
  return passes == 2u;
}

// Diagonalises A (n x n, state A) and accumulates the rotations in V (state V, identity on entry).
// Returns false if it has not converged in 100 sweeps (or lavapipe cut it short).
bool jacobi(uint n) {
  uint lid = gl_LocalInvocationIndex;
  bool done = false;
  for (int sweep = 1; sweep <= 100 && !done; ++sweep) {
    if (off_diagonal(n) == 0.0) {
      done = true;
      break;
    }
    for (uint p = 0u; p < n; ++p)
      for (uint q = p + 1u; q < n; ++q) {
        double apq = A(p, q);
        if (apq == 0.0) continue;
        double app = A(p, p), aqq = A(q, q);
        // After a few sweeps an entry too small to change either diagonal entry is dropped.
        double g = 100.0 * abs(apq);
        if (sweep > 4 && abs(app) + g == abs(app) && abs(aqq) + g == abs(aqq)) {
          sync();
          if (lid == 0u) A(p, q) = A(q, p) = 0.0;
          sync();
          continue;
        }
        double theta = (aqq - app) / (2.0 * apq);
        double t = 1.0 / (abs(theta) + sqrt(theta * theta + 1.0));
        if (abs(theta) > 1e150LF) t = 0.5 / abs(theta);  // theta^2 would overflow
        if (theta < 0.0) t = -t;
        double c = 1.0 / sqrt(t * t + 1.0), s = t * c;
        double rp[ROWS_PER_INVOCATION], rq[ROWS_PER_INVOCATION];
        for (uint e = 0u; e < ROWS_PER_INVOCATION; ++e) {
          uint r = lid + e * G;
          rp[e] = r < n ? A(r, p) : 0.0;
          rq[e] = r < n ? A(r, q) : 0.0;
        }
        sync();
        for (uint e = 0u; e < ROWS_PER_INVOCATION; ++e) {
          uint r = lid + e * G;
          if (r >= n) break;
          if (r != p && r != q) {
            A(r, p) = A(p, r) = c * rp[e] - s * rq[e];
            A(r, q) = A(q, r) = s * rp[e] + c * rq[e];
          }
          double vrp = V(r, p), vrq = V(r, q);
          V(r, p) = c * vrp - s * vrq;
          V(r, q) = s * vrp + c * vrq;
        }
        if (lid == 0u) {
          A(p, p) -= t * apq;
          A(q, q) += t * apq;
          A(p, q) = A(q, p) = 0.0;
        }
        sync();
      }
  }
  bool converged = done || off_diagonal(n) == 0.0;  // the last sweep may have zeroed everything
  return converged && loops_intact();
}

// A = the n x n matrix at `from` (row stride `stride`), symmetrised; V = identity.
void load(uint from, uint stride, uint n) {
  for (uint e = gl_LocalInvocationIndex; e < n * n; e += G) {
    uint i = e / n, l = e % n, lo = min(i, l), hi = max(i, l);
    A(i, l) = i == l ? state[from + i * stride + i]
                     : 0.5 * (state[from + lo * stride + hi] + state[from + hi * stride + lo]);
    V(i, l) = i == l ? 1.0 : 0.0;
  }
  sync();
}

void ritz() {
  uint n = params.block, k = params.components, lid = gl_LocalInvocationIndex;
  uint now = SGB_PCA_STATE_THETA + (params.iteration & 1u) * SGB_PCA_MAX_BLOCK;
  uint before = SGB_PCA_STATE_THETA + ((params.iteration + 1u) & 1u) * SGB_PCA_MAX_BLOCK;
  load(SGB_PCA_STATE_H, n, n);
  bool converged = jacobi(n);
  // Stable descending sort: an eigenvalue's rank counts the larger ones and the equal ones before it.
  for (uint i = lid; i < n; i += G) {
    double d = A(i, i);
    uint rank = 0u;
    for (uint j = 0u; j < n; ++j) {
      double e = A(j, j);
      if (e > d || (e == d && j < i)) ++rank;
    }
    state[now + rank] = d;
    stats[SGB_PCA_STATS_THETA + rank] = d;
    for (uint r = 0u; r < n; ++r) state[SGB_PCA_STATE_VS + rank * n + r] = V(r, i);
  }
  sync();
  if (lid != 0u) return;
  uint nonzero = 0u;
  if (state[now] > 0.0)
    while (nonzero < k && state[now + nonzero] > params.zero_ratio * state[now]) ++nonzero;
  double change = 0.0;
  if (params.iteration > 1u)
    for (uint i = 0u; i < nonzero; ++i)
      change = max(change, abs(state[now + i] - state[before + i]) / state[now + i]);
  state[SGB_PCA_STATE_NONZERO + (params.iteration & 1u)] = double(nonzero);
  stats[SGB_PCA_STATS_NONZERO] = double(nonzero);
  stats[SGB_PCA_STATS_CHANGE] = change;
  stats[SGB_PCA_STATS_RITZ_FAILED] = converged ? 0.0 : 1.0;
  if (params.iteration == 1u) {
    double total = 0.0;
    for (uint j = 0u; j < params.columns; ++j) total += variance[j];
    stats[SGB_PCA_STATS_TOTAL_VARIANCE] = total * params.scale;
  }
}

void angle() {
  uint nonzero = uint(state[SGB_PCA_STATE_NONZERO + (params.iteration & 1u)]);
  uint before = uint(state[SGB_PCA_STATE_NONZERO + ((params.iteration + 1u) & 1u)]);
  if (nonzero == 0u || nonzero != before) {
    if (gl_LocalInvocationIndex == 0u) stats[SGB_PCA_STATS_SIN2] = 0.0;
    return;
  }
  uint n = nonzero;
  load(SGB_PCA_STATE_G, params.count_b, n);
  bool converged = jacobi(n);
  if (gl_LocalInvocationIndex != 0u) return;
  double largest = A(0u, 0u);
  for (uint i = 1u; i < n; ++i) largest = max(largest, A(i, i));
  stats[SGB_PCA_STATS_SIN2] = largest;
  stats[SGB_PCA_STATS_ANGLE_FAILED] = converged ? 0.0 : 1.0;
}

void main() {
  if (params.mode == SGB_PCA_MODE_RITZ)
    ritz();
  else
    angle();
}
