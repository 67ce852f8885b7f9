#ifndef SGB_SHARED_PCA_H
#define SGB_SHARED_PCA_H
// Layouts of the PCA on the device (bake/device_pca.h; the steps are bake/pca.h's):
//
//   data pass, per batch of rows (float data, float64 products and sums):
//     pca_mean.comp:       mean_sum += sum_r X[r]; on the last batch mean = mean_sum / rows      (step 1)
//     pca_project.comp:    Z = (X - mean) Q^T          (rows x block)                             (step 3a)
//     pca_accumulate.comp: Y += Z^T (X - mean)         (block x columns, float64), and on the first
//                          pass variance += (X - mean)^2 per column                               (step 3a)
//   small steps, once per iteration (float64 throughout):
//     pca_gram.comp:       G = scale A B^T             (H = Q Y^T / rows; the angle's R R^T)      (3b, 3d)
//     pca_small.comp:      one work group: mode RITZ, H = V diag(theta) V^T by cyclic Jacobi,
//                          sorted, nonzero count, eigenvalue change, total variance;
//                          mode ANGLE, the largest eigenvalue of R R^T (sin^2 of the angle)        (3c, 3d)
//     pca_ritz.comp:       U = V^T Q and CU = V^T Y / rows                                        (3c)
//     pca_residual.comp:   R_i = U_i minus its projection on the previous top vectors, twice      (3d)
//     pca_orthonormalise.comp: a dispatch per vector: Q = MGS2(CU) with replacement vectors, or the
//                          start block from pca_start_value (stream 0)                            (2, 3f)
//
// X is row-major rows x columns, float; everything else is float64. `columns` here is always the
// padded count, a multiple of 4 (rows are read as vec4: lavapipe issues loads one by one, so a vec4
// is 4x fewer); the padding columns are zero in X, mean, Q and every vector, which changes no sum.
// Z rows have `block` = the block padded to SGB_PCA_CHUNK vectors, and the vector buffers (Q, Y, U,
// CU, R) hold that many rows (the padding vectors zero).
//
// Register tiles (lavapipe has no cache for buffer loads beyond the CPU's, and issues every lane's
// load separately, so the win is arithmetic per value loaded): pca-project computes a tile of
// SGB_PCA_PROJECT_ROWS rows x SGB_PCA_PROJECT_VECTORS vectors of Z per invocation over all columns;
// pca-accumulate a tile of SGB_PCA_ACCUMULATE_VECTORS vectors x 4 SGB_PCA_ACCUMULATE_COLUMNS4 columns of Y
// over the batch's rows.
//
// State (binding STATE, float64, offsets in doubles): the Jacobi work areas and the previous
// iteration's Ritz values. Stats (binding STATS, float64): what the host reads back every iteration.
#include "shared/common.h"

#define SGB_PCA_GROUP 64               // invocations per work group of the parallel kernels
#define SGB_PCA_SMALL_GROUP 32         // pca-small (one work group)
#define SGB_PCA_VECTOR_GROUP 128       // pca-residual and pca-orthonormalise (a power of 2)
#define SGB_PCA_CHUNK 16               // the block is padded to a multiple of this (and of the tiles)
#define SGB_PCA_PROJECT_ROWS 8
#define SGB_PCA_PROJECT_VECTORS 8
#define SGB_PCA_ACCUMULATE_VECTORS 16
#define SGB_PCA_ACCUMULATE_COLUMNS4 2   // vec4s of columns per invocation
// b = k + oversampling at most. lavapipe ends a shader invocation's loops after 65,535 iterations of
// all of them together (pca_orthonormalise.comp): pca-small's Jacobi makes about b^2 of them per sweep,
// so 64 leaves room for 15 sweeps (the host's converge in 6-10), and one that is cut short reports
// that it did not converge.
#define SGB_PCA_MAX_BLOCK 64

// Bindings of the data-pass kernels.
#define SGB_PCA_BINDING_X 0
#define SGB_PCA_BINDING_MEAN 1     // mean (project, accumulate); the sum (pca-mean)
#define SGB_PCA_BINDING_Q 2        // project: Q (read); accumulate: Z (read); pca-mean: the mean (written)
#define SGB_PCA_BINDING_OUT 3      // project: Z (written); accumulate: Y (read-write)
#define SGB_PCA_BINDING_VARIANCE 4 // accumulate: per-column sum of squares (read-write)

// Bindings of the small-step kernels.
#define SGB_PCA_BINDING_A 0        // gram: A; ritz: Q; residual: U; orthonormalise: CU (read-write)
#define SGB_PCA_BINDING_B 1        // gram: B; ritz: Y; residual: previous U; orthonormalise: Q (written)
#define SGB_PCA_BINDING_C 2        // ritz: U (written); residual: R (written)
#define SGB_PCA_BINDING_D 3        // ritz: CU (written); pca-small: the variance sums
#define SGB_PCA_BINDING_STATE 4
#define SGB_PCA_BINDING_STATS 5

// Data-pass flags.
#define SGB_PCA_FLAG_FIRST_BATCH 1u   // overwrite the sums instead of adding to them
#define SGB_PCA_FLAG_LAST_BATCH 2u    // pca-mean: divide and write the means
#define SGB_PCA_FLAG_VARIANCE 4u      // pca-accumulate: also sum the squares

// pca-small modes.
#define SGB_PCA_MODE_RITZ 0u
#define SGB_PCA_MODE_ANGLE 1u

// pca-orthonormalise modes.
#define SGB_PCA_MODE_START 0u     // Q = orthonormalise(start block, stream 0)
#define SGB_PCA_MODE_NEXT 1u      // Q = orthonormalise(CU, stream = iteration)

// State offsets (doubles).
#define SGB_PCA_STATE_H 0                                                     // b x b, from pca-gram
#define SGB_PCA_STATE_A (SGB_PCA_STATE_H + SGB_PCA_MAX_BLOCK * SGB_PCA_MAX_BLOCK)  // Jacobi matrix
#define SGB_PCA_STATE_V (SGB_PCA_STATE_A + SGB_PCA_MAX_BLOCK * SGB_PCA_MAX_BLOCK)  // Jacobi rotations
#define SGB_PCA_STATE_VS (SGB_PCA_STATE_V + SGB_PCA_MAX_BLOCK * SGB_PCA_MAX_BLOCK) // sorted eigenvectors (rows)
#define SGB_PCA_STATE_G (SGB_PCA_STATE_VS + SGB_PCA_MAX_BLOCK * SGB_PCA_MAX_BLOCK) // R R^T, from pca-gram
#define SGB_PCA_STATE_THETA (SGB_PCA_STATE_G + SGB_PCA_MAX_BLOCK * SGB_PCA_MAX_BLOCK) // [2][b]: by iteration parity
#define SGB_PCA_STATE_NONZERO (SGB_PCA_STATE_THETA + 2 * SGB_PCA_MAX_BLOCK)   // [2]: by iteration parity
#define SGB_PCA_STATE_SCALE (SGB_PCA_STATE_NONZERO + 2)  // the block's largest norm, for pca-orthonormalise
#define SGB_PCA_STATE_SIZE (SGB_PCA_STATE_SCALE + 1)

// Stats offsets (doubles), read back after every iteration.
#define SGB_PCA_STATS_NONZERO 0         // top-k Ritz values above zero_eigenvalue_ratio * largest
#define SGB_PCA_STATS_CHANGE 1          // largest relative eigenvalue change (iteration > 1)
#define SGB_PCA_STATS_SIN2 2            // sin^2 of the largest principal angle (when comparable)
#define SGB_PCA_STATS_TOTAL_VARIANCE 3  // written on the first iteration
#define SGB_PCA_STATS_RITZ_FAILED 4     // 1: Jacobi of H did not converge in 100 sweeps
#define SGB_PCA_STATS_ANGLE_FAILED 5    // 1: Jacobi of R R^T did not converge
#define SGB_PCA_STATS_ORTHO_FAILED 6    // 1 + the vector: 8 replacements vanished (a bug)
#define SGB_PCA_STATS_THETA 8           // b Ritz values, descending
#define SGB_PCA_STATS_SIZE (SGB_PCA_STATS_THETA + SGB_PCA_MAX_BLOCK)

SGB_GPU_BEGIN
// The data-pass kernels.
struct PcaParams {
  uint rows;     // rows of this batch
  uint columns;  // padded, a multiple of 4
  uint block;    // padded, a multiple of SGB_PCA_CHUNK
  uint flags;    // SGB_PCA_FLAG_*
  double inv_rows;  // pca-mean: 1 / the source's rows
  double pad0;
};

// The small-step kernels.
struct PcaSmallParams {
  uint columns;     // padded
  uint block;       // b (unpadded)
  uint components;  // k
  uint iteration;   // 1-based; 0 for the start block
  uint seed;
  uint mode;        // SGB_PCA_MODE_*
  uint count_a;     // pca-gram: rows of A and B; pca-residual: vectors
  uint count_b;
  uint out_offset;  // pca-gram: where G goes in the state
  uint real_columns;  // unpadded: replacement vectors have zeros beyond it
  double scale;          // pca-gram, pca-ritz (CU): the factor applied to the sums
  double zero_ratio;     // PcaOptions::zero_eigenvalue_ratio
  double pad0;
};
SGB_GPU_END
SGB_CHECK_SIZE(sgb::gpu::PcaParams, 32)
SGB_CHECK_OFFSET(sgb::gpu::PcaParams, inv_rows, 16)
SGB_CHECK_SIZE(sgb::gpu::PcaSmallParams, 64)
SGB_CHECK_OFFSET(sgb::gpu::PcaSmallParams, scale, 40)
SGB_CHECK_OFFSET(sgb::gpu::PcaSmallParams, zero_ratio, 48)

#endif
