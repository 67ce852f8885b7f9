#ifndef SGB_LIB_SG_VISIBILITY_GLSL
#define SGB_LIB_SG_VISIBILITY_GLSL
// visible_part and the SSDF's sentinels, shared with the host: shared/sg_visibility.h.
#include "shared/sg_visibility.h"

#endif
