#pragma once
// EXR and PNG output, EXR input, through OpenImageIO. Writes are atomic: the image goes to a
// temporary file in the same folder, then is renamed over the target, so a crash or a full disk
// never leaves a half-written file under the target name.
#include <string>
#include <vector>

#include "image/image.h"

namespace sgb {

struct ExrWriteOptions {
  bool half = false;                      // store as half floats (float32 by default)
  std::vector<std::string> channel_names;  // default: R,G,B[,A] / Y for 1 channel
                                           // (R,G for 2; channel4, channel5, ... past 4)
};

// Throws sgb::Error naming the path and the reason (folder missing, not writable, ...).
// The folder must exist (it is not created). Compression is always ZIP. Metadata: ints must fit
// 32 bits (EXR has no 64-bit int attribute), floats are stored as doubles, names must be unique and
// "compression" and "oiio:*" are reserved. With `half`, values that overflow to Inf are logged.
// Note: OpenEXR stores channels sorted by name, and read_exr returns R,G,B,A first and then the
// others alphabetically, so custom channel names may come back in another order (data follows names).
void write_exr(const std::string& path, const ImageF& image, const std::vector<ImageAttribute>& metadata = {},
               const ExrWriteOptions& options = {});

// Removes the temporary files that writers for `target` left behind when their process died before
// renaming (killed mid-write): "<target>.tmp-<pid>-..." whose process no longer runs. Returns how
// many it removed; files of running processes (a concurrent writer) are left alone.
uint32_t remove_stale_temporaries(const std::string& target);

// Tone-mapped preview for people: exposure 2^exposure_ev, then the sRGB transfer curve, 8 bit.
// RGB from the first 3 channels (R,G,0 for 2 channels), grey for 1 channel; NaN shows as 0.
void write_png_preview(const std::string& path, const ImageF& image, float exposure_ev = 0.0f);

struct ExrContents {
  ImageF image;
  std::vector<std::string> channel_names;
  std::vector<ImageAttribute> metadata;  // every attribute OIIO reports, as strings/ints/floats
};

struct ExrReadOptions {
  uint64_t max_pixels = uint64_t(1) << 26;  // checked against the header before allocating
  // Accept NaN and Inf texels (returned as they are) instead of throwing. For images under test,
  // whose non-finite values are errors to count (compare); references and golden images stay finite.
  bool allow_non_finite = false;
};

// Reads an EXR (only EXR: the format is checked before decoding). Caps the size at
// max_pixels before allocating, rejects deep images, and by default reports non-finite texels as
// an error (the caller decides what a valid file is: golden images must be finite). Reads the
// first subimage at full resolution; more than 64 channels is treated as a corrupt header.
// Throws sgb::InputError for a missing, foreign, corrupt, deep, oversized or (unless
// allow_non_finite) non-finite file.
ExrContents read_exr(const std::string& path, const ExrReadOptions& options);
ExrContents read_exr(const std::string& path, uint64_t max_pixels = ExrReadOptions{}.max_pixels);

}  // namespace sgb
