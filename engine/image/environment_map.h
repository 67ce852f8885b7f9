#pragma once
// Equirectangular environment maps (.hdr Radiance RGBE and .exr only), with the lookup
// convention of METHOD.md section 5 (same as Mitsuba 3):
//   u = frac(atan2(d.x, -d.z) / (2 pi)),  v = acos(d.y) / pi,  row 0 = zenith (+Y).
#include <cstdint>
#include <string>

#include "image/image.h"

namespace sgb {

struct EnvironmentMapLimits {
  uint32_t max_width = 16384;
  uint32_t max_height = 8192;
};

struct EnvironmentMap {
  ImageF radiance;             // 3 channels, linear RGB
  std::string path;
  uint64_t replaced_texels = 0;  // non-finite or negative texels set to 0 (a warning says so)
};

// Checks the extension and the file's actual format (OIIO format name "hdr" or "openexr")
// before decoding, the dimensions against the limits (aspect 2:1 is not required), and
// replaces non-finite and negative texel values with 0, logging one warning with the count.
// Throws sgb::InputError naming the file and what was wrong.
EnvironmentMap load_environment_map(const std::string& path, const EnvironmentMapLimits& limits = {});

// The convention, on the host (tests and the reference tracer use these).
struct EquirectUV { double u, v; };
EquirectUV direction_to_equirect(double dx, double dy, double dz);
void equirect_to_direction(double u, double v, double& dx, double& dy, double& dz);

}  // namespace sgb
