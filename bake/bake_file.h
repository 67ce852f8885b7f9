#pragma once
// The bake file: one shard of the per-vertex distance-map bake (METHOD.md sections 1 and 3) on disk.
//
// FORMAT, version 2 (kBakeFormatVersion; version 1 had no visibility fields). All integers little-endian, floats IEEE-754 binary32.
//
//   offset  size  field
//   ------  ----  -----------------------------------------------------------------------------
//        0     8  magic "SGBBAKE\0"
//        8     4  u32 format version (2). A reader refuses any other version: re-bake.
//       12     4  u32 header size in bytes (120 in versions 1 and 2): where the section table starts
//       16     8  u64 file size in bytes: exactly the size on disk (a short file is truncated)
//       24     8  u64 geometry hash: the scene's geometry as the caller hashes it; stored, compared
//       32    80  BakeParameters (below): the settings the bake was made with
//      112     4  u32 section count, at most kBakeMaxSections
//      116     4  u32 header checksum: CRC-32C of bytes [0, 120 + 72 * section count), the header
//                 AND the section table, read with this field as zero
//      120  72*n  section table, one 72-byte entry per section:
//                   +0  char[24] name: printable ASCII, NUL-terminated, NUL-padded, unique
//                   +24 u32 element type: 1 = f32, 2 = f16 (binary16), 3 = u32, 4 = u8
//                   +28 u32 reserved, zero
//                   +32 u64 offset of the data from the start of the file
//                   +40 u64 byte size = element size x rows x columns
//                   +48 u64 rows
//                   +56 u64 columns (row-major: element (r, c) at r * columns + c)
//                   +64 u64 checksum: CRC-32C of the data, zero-extended (upper 32 bits zero)
//        .     .  section data, in table order, each starting at the next multiple of 64 bytes
//                 after the end of the table or of the previous section; the gaps are zero bytes.
//                 The file ends where the last section's data ends (at the table's end if none).
//
// The layout is canonical: a reader computes every offset from the sizes and accepts nothing
// else, so every byte of a valid file is covered by a checksum (header and table, each section)
// or must be zero (the gaps). Any single flipped bit, any truncation, any appended byte is an
// error; CRC-32C detects every error burst of up to 32 bits.
//
// WRITING is atomic: the data goes to a temporary file in the same folder ("<path>.tmp-<pid>-<random>"),
// which is flushed, fsync'ed, closed and then renamed over <path>. A bake killed at any moment
// leaves either the old file or no file under <path>, plus at most one stray temporary file, never
// a partial file under the final name.
//
// READING validates everything before trusting anything (sizes against the real file size before
// any allocation, checked 64-bit arithmetic), then the caller's expectations (geometry hash,
// parameters, sections and their shapes), then every section's checksum. Every failure is a
// BakeFileError that names the file, the section, what was wrong and what to do, with a kind that
// tells a cache whether to re-bake silently or to warn.
#include <array>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "core/error.h"

namespace sgb::bake {

inline constexpr uint32_t kBakeFormatVersion = 2;
inline constexpr std::array<char, 8> kBakeMagic = {'S', 'G', 'B', 'B', 'A', 'K', 'E', '\0'};
inline constexpr uint32_t kBakeHeaderBytes = 120;
inline constexpr uint32_t kBakeSectionEntryBytes = 72;
inline constexpr uint32_t kBakeSectionNameBytes = 24;  // including the terminating NUL
inline constexpr uint32_t kBakeSectionAlignment = 64;
inline constexpr uint32_t kBakeMaxSections = 256;

// The settings a bake was made with. Written to the file byte for byte (this struct IS the
// on-disk layout: fixed-size fields, explicit padding, no bool); compared bit for bit.
struct BakeParameters {
  uint32_t map_resolution = 0;        // distance maps are map_resolution x map_resolution texels
  uint32_t pca_terms = 0;             // N_D, the eigenvectors kept (paper eq. 3)
  uint32_t vertex_begin = 0;          // this shard holds the scene's vertices [vertex_begin, vertex_end)
  uint32_t vertex_end = 0;
  uint32_t vertex_total = 0;          // vertices in the whole scene
  uint32_t miss_encoding = 0;         // how a direction with no hit is stored (METHOD.md 3.3); id owned by the bake
  uint32_t hemisphere_mapping = 0;    // hemisphere-to-square mapping (METHOD.md 3.2); id owned by the bake
  float distance_scale = 0.0f;        // the scene bound the distance encoding uses, in metres
  uint32_t cube_face_resolution = 0;  // texels per side of a cube-map face rendered per vertex
  uint32_t padding0 = 0;              // zero; aligns the u64 fields
  uint64_t parameters_hash = 0;       // the caller's hash of every other setting that changes the result
  uint32_t visibility_resolution = 0; // the visibility (SSDF) maps are visibility_resolution^2 texels; 0: none
  uint32_t visibility_terms = 0;      // the visibility PCA's eigenvectors kept
  uint64_t reserved[3] = {};          // zero; room for fields of later versions
};
static_assert(sizeof(BakeParameters) == 80);
static_assert(offsetof(BakeParameters, distance_scale) == 28);
static_assert(offsetof(BakeParameters, parameters_hash) == 40);
static_assert(offsetof(BakeParameters, visibility_resolution) == 48);
static_assert(offsetof(BakeParameters, reserved) == 56);

// The parameters as a readable list "map_resolution=128, pca_terms=48, ..." (for messages and logs).
std::string to_string(const BakeParameters& parameters);

enum class ElementType : uint32_t { F32 = 1, F16 = 2, U32 = 3, U8 = 4 };
uint32_t element_bytes(ElementType type);        // 4, 2, 4, 1
std::string_view to_string(ElementType type);    // "f32", "f16", "u32", "u8"

// One named two-dimensional array (rows x columns, row-major) of the file, as raw little-endian
// bytes. Names are kebab-case by convention ("pca-mean", "pca-eigenvectors"), 1 to 23 characters.
struct BakeSection {
  std::string name;
  ElementType type = ElementType::F32;
  uint64_t rows = 0;
  uint64_t columns = 0;
  std::vector<uint8_t> bytes;
  bool operator==(const BakeSection&) const = default;
};

// A section of floats stored as `storage` (F32, or F16 rounded to nearest even). values.size() must
// be rows * columns. F16 throws sgb::Error naming the element if a value is not finite or rounds
// beyond float16's largest finite value, 65504 (store that section as F32, or rescale it).
BakeSection make_float_section(std::string name, ElementType storage, std::span<const float> values,
                               uint64_t rows, uint64_t columns);
BakeSection make_u32_section(std::string name, std::span<const uint32_t> values, uint64_t rows, uint64_t columns);
BakeSection make_u8_section(std::string name, std::span<const uint8_t> values, uint64_t rows, uint64_t columns);

// The values of an F32 or F16 section as floats (F16 decoded exactly); sgb::Error for other types.
std::vector<float> section_floats(const BakeSection& section);
// The values of a U32 section; sgb::Error for other types.
std::vector<uint32_t> section_u32s(const BakeSection& section);

// IEEE-754 binary16 conversions. float16_from_float rounds to nearest, ties to even, and returns
// nullopt for a value that is not finite or whose rounded magnitude exceeds 65504.
std::optional<uint16_t> float16_from_float(float value);
float float_from_float16(uint16_t bits);

// CRC-32C (Castagnoli, reflected polynomial 0x82F63B78, the iSCSI/ext4 checksum). Chainable:
// crc32c(b, crc32c(a)) == crc32c(a followed by b). Uses the SSE4.2 instruction where the CPU has it.
uint32_t crc32c(std::span<const uint8_t> bytes, uint32_t crc = 0);

struct BakeFileHeader {
  uint64_t geometry_hash = 0;
  BakeParameters parameters;
};

// Writes the file atomically (see the top of this file). Throws sgb::Error naming the path and the
// reason (the folder is missing or not writable, the disk is full, invalid sections: a name that
// is empty, too long, not printable ASCII or repeated; bytes that do not match type x rows x
// columns; vertex_begin > vertex_end > vertex_total; nonzero padding or reserved fields). On any
// failure the temporary file is removed and <path> is untouched.
void write_bake_file(const std::string& path, const BakeFileHeader& header, const std::vector<BakeSection>& sections);

// What a caller requires of a file beyond its being intact.
struct SectionExpectation {
  std::string name;
  ElementType type = ElementType::F32;
  std::optional<uint64_t> rows;     // nullopt: any
  std::optional<uint64_t> columns;  // nullopt: any
  bool f16_accepted = false;        // with type F32: an F16 section is accepted as well
};
struct BakeExpectation {
  std::optional<uint64_t> geometry_hash;
  std::optional<BakeParameters> parameters;  // compared field by field, bit for bit
  std::vector<SectionExpectation> sections;  // each must be present, with this type and shape
};

struct BakeFile {
  std::string path;
  BakeFileHeader header;
  std::vector<BakeSection> sections;  // in file order

  const BakeSection* find_section(std::string_view name) const;  // nullptr if absent
  // Throws BakeFileError (SectionMismatch) naming the sections the file has if `name` is absent.
  const BakeSection& section(std::string_view name) const;
};

// Why a bake file cannot be used. A cache re-bakes silently on Missing, GeometryMismatch and
// ParameterMismatch (the scene or the settings changed), re-bakes with a note on VersionMismatch
// (another build of sgbounce), and re-bakes with a warning on Corrupt and SectionMismatch (the
// disk, a crash outside the atomic write, or a bug). Unreadable (a folder, no permission, an I/O
// error) is not solved by a re-bake: report it.
enum class BakeFileErrorKind {
  Missing,            // no file at the path
  Unreadable,         // something at the path that cannot be read as a file
  Corrupt,            // not a bake file, truncated, a checksum or a layout rule fails
  VersionMismatch,    // another format version
  GeometryMismatch,   // made for other scene geometry
  ParameterMismatch,  // made with other bake parameters
  SectionMismatch,    // intact, right parameters, but a required section is absent or of another type or shape
};
std::string_view to_string(BakeFileErrorKind kind);

class BakeFileError : public sgb::InputError {
 public:
  // what(): "bake file <path>[, section '<section>']: <detail>. <what to do>".
  BakeFileError(BakeFileErrorKind kind, std::string path, std::string section, const std::string& detail);
  BakeFileErrorKind kind() const { return kind_; }
  const std::string& path() const { return path_; }
  const std::string& section() const { return section_; }  // empty if the error is not about one section

 private:
  BakeFileErrorKind kind_;
  std::string path_;
  std::string section_;
};

// Reads and validates the file (see the top of this file); throws BakeFileError, never anything
// else for a bad file (std::bad_alloc remains possible for a valid file larger than memory).
BakeFile read_bake_file(const std::string& path, const BakeExpectation& expectation = {});

namespace detail {
// Test seam: where the writer stands. The observer is called at each stage with the bytes in the
// temporary file so far; a test kills the process there to check what a crash leaves behind.
enum class WriteStage {
  TempOpened,      // the temporary file exists, empty
  TableWritten,    // header and section table written
  SectionWritten,  // one more section's data written (once per section)
  Flushed,         // everything written and fsync'ed, file closed, not yet renamed
  Renamed,         // renamed over the final path
};
using WriteObserver = std::function<void(WriteStage stage, uint64_t bytes_written)>;
void write_bake_file(const std::string& path, const BakeFileHeader& header, const std::vector<BakeSection>& sections,
                     const WriteObserver& observer);

// The portable table-driven CRC-32C (slicing by 8), for checking the hardware path against.
uint32_t crc32c_portable(std::span<const uint8_t> bytes, uint32_t crc = 0);
}  // namespace detail

}  // namespace sgb::bake
