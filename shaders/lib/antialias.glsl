#ifndef SGB_LIB_ANTIALIAS_GLSL
#define SGB_LIB_ANTIALIAS_GLSL
// The stacked antialiasing sub-samples (shared/antialias.h): gbuffer-aa marks every slot past the
// compacted list's end with triangle SGB_AA_SKIPPED; the per-pixel passes after it test their
// slot (the skipped slots fill whole tiles at the end of each layer, so the lanes of those work
// groups agree). They run their body in a loop of zero or one trips rather than under an if:
// lavapipe leaves a loop once no lane is in it, but runs both sides of an if.
#include "shared/antialias.h"

#define SGB_AA_SLOT_SKIPPED(g_geometric, pixel) \
  (floatBitsToUint(imageLoad(g_geometric, (pixel)).w) == SGB_AA_SKIPPED)

#endif
