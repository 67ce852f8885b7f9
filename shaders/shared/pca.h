#ifndef SGB_SHARED_PCA_H
#define SGB_SHARED_PCA_H
// Layout of the PCA data pass on the device (bake/pca.h step 3a, for one batch of rows):
//   pca_project.comp:    Z = (X - mean) Q^T          (rows x block), one work group per row;
//   pca_accumulate.comp: Y = Z^T (X - mean)          (block x columns), one invocation per column.
// X is row-major rows x columns, Q and Y block x columns, Z rows x block, all float. columns must
// be a multiple of 4 (rows are read as vec4: lavapipe does loads one by one, so a vec4 is 4x
// fewer) and block a multiple of SGB_PCA_CHUNK: the host pads with zeros, which change no sum.
// Both kernels sweep the block SGB_PCA_CHUNK vectors at a time, accumulators in registers.
#include "shared/common.h"

#define SGB_PCA_GROUP 64
#define SGB_PCA_CHUNK 8
#define SGB_PCA_BINDING_X 0
#define SGB_PCA_BINDING_MEAN 1
#define SGB_PCA_BINDING_Q 2     // project: Q (read); accumulate: Z (read)
#define SGB_PCA_BINDING_OUT 3   // project: Z (written); accumulate: Y (written)

SGB_GPU_BEGIN
struct PcaParams {
  uint rows;
  uint columns;
  uint block;
  uint pad0;
};
SGB_GPU_END
SGB_CHECK_SIZE(sgb::gpu::PcaParams, 16)

#endif
