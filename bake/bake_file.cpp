// The bake file: writer, reader and their checksum (the format is specified in bake_file.h).
//
// The writer
//   1. validates the sections and parameters (a bad name or size is a bug of the caller: sgb::Error);
//   2. computes the canonical layout and every section's CRC-32C, then the header and table bytes;
//   3. writes them to a fresh temporary file beside the target (O_EXCL, unique name), fsyncs and
//      closes it (close can report a deferred write error), and only then renames it over the
//      target; any failure on the way removes the temporary file.
// The reader
//   1. opens without following into FIFOs or devices (O_NONBLOCK, then a regular-file check);
//   2. checks magic, version, header size, section count, then the checksum of header and table,
//      then the recorded file size against the real one: from here on sizes are trustworthy;
//   3. checks every table entry (name, type, size = element size x rows x columns in checked 64-bit
//      arithmetic, offset = the canonical offset) against the real file size, so nothing is
//      allocated beyond what the file holds;
//   4. checks the caller's expectations (cheap: before any data is read);
//   5. reads every section, checks that the gaps are zero and the data's CRC-32C.
#include "bake/bake_file.h"

#include <fcntl.h>
#include <fmt/format.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <bit>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <random>
#include <set>

#if defined(__x86_64__)
#include <nmmintrin.h>
#endif

namespace sgb::bake {
namespace {

static_assert(std::endian::native == std::endian::little, "the bake file is little-endian; add byte swapping");
static_assert(std::numeric_limits<float>::is_iec559, "the bake file stores IEEE-754 floats");

// Header fields (bake_file.h, FORMAT).
constexpr size_t kAtMagic = 0;
constexpr size_t kAtVersion = 8;
constexpr size_t kAtHeaderSize = 12;
constexpr size_t kAtFileSize = 16;
constexpr size_t kAtGeometryHash = 24;
constexpr size_t kAtParameters = 32;
constexpr size_t kAtSectionCount = 112;
constexpr size_t kAtHeaderChecksum = 116;
static_assert(kAtParameters + sizeof(BakeParameters) == kAtSectionCount);
static_assert(kAtHeaderChecksum + 4 == kBakeHeaderBytes);

// Section table entry fields.
constexpr size_t kAtName = 0;
constexpr size_t kAtType = 24;
constexpr size_t kAtEntryReserved = 28;
constexpr size_t kAtOffset = 32;
constexpr size_t kAtSize = 40;
constexpr size_t kAtRows = 48;
constexpr size_t kAtColumns = 56;
constexpr size_t kAtChecksum = 64;
static_assert(kAtType == kBakeSectionNameBytes);
static_assert(kAtChecksum + 8 == kBakeSectionEntryBytes);

// Writes go out in pieces of this size: one write(2) call moves at most about 2 GiB on Linux.
constexpr uint64_t kIoChunkBytes = uint64_t(64) << 20;

template <class T>
void put(std::vector<uint8_t>& bytes, size_t at, const T& value) {
  std::memcpy(bytes.data() + at, &value, sizeof(T));
}
template <class T>
T get(const uint8_t* p) {
  T value;
  std::memcpy(&value, p, sizeof(T));
  return value;
}

std::optional<uint64_t> checked_mul(uint64_t a, uint64_t b) {
  uint64_t r;
  if (__builtin_mul_overflow(a, b, &r)) return std::nullopt;
  return r;
}
std::optional<uint64_t> checked_add(uint64_t a, uint64_t b) {
  uint64_t r;
  if (__builtin_add_overflow(a, b, &r)) return std::nullopt;
  return r;
}
std::optional<uint64_t> align_up(uint64_t x) {
  auto y = checked_add(x, kBakeSectionAlignment - 1);
  if (!y) return std::nullopt;
  return *y & ~uint64_t(kBakeSectionAlignment - 1);
}

// element size x rows x columns, or nullopt on 64-bit overflow.
std::optional<uint64_t> section_bytes(ElementType type, uint64_t rows, uint64_t columns) {
  auto n = checked_mul(rows, columns);
  if (!n) return std::nullopt;
  return checked_mul(*n, element_bytes(type));
}

bool known_type(uint32_t type) { return type >= 1 && type <= 4; }

std::string shape_text(ElementType type, uint64_t rows, uint64_t columns) {
  return fmt::format("{} {} x {}", to_string(type), rows, columns);
}

// ---- CRC-32C ----------------------------------------------------------------------------------

constexpr uint32_t kCrc32cPolynomial = 0x82F63B78u;  // reflected 0x1EDC6F41

// Slicing by 8 (tables[k][b]: the CRC of byte b followed by k zero bytes), built at compile time.
using CrcTables = std::array<std::array<uint32_t, 256>, 8>;
constexpr CrcTables make_crc_tables() {
  CrcTables t{};
  for (uint32_t b = 0; b < 256; ++b) {
    uint32_t c = b;
    for (int bit = 0; bit < 8; ++bit) c = (c & 1) ? (c >> 1) ^ kCrc32cPolynomial : c >> 1;
    t[0][b] = c;
  }
  for (uint32_t b = 0; b < 256; ++b)
    for (size_t k = 1; k < 8; ++k) t[k][b] = (t[k - 1][b] >> 8) ^ t[0][t[k - 1][b] & 0xFF];
  return t;
}
constexpr CrcTables kCrcTables = make_crc_tables();

uint32_t crc32c_slice8(const uint8_t* p, size_t n, uint32_t crc) {
  const auto& t = kCrcTables;
  uint32_t c = ~crc;
  for (; n >= 8; p += 8, n -= 8) {
    const uint32_t lo = get<uint32_t>(p) ^ c;
    const uint32_t hi = get<uint32_t>(p + 4);
    c = t[7][lo & 0xFF] ^ t[6][(lo >> 8) & 0xFF] ^ t[5][(lo >> 16) & 0xFF] ^ t[4][lo >> 24] ^ t[3][hi & 0xFF] ^
        t[2][(hi >> 8) & 0xFF] ^ t[1][(hi >> 16) & 0xFF] ^ t[0][hi >> 24];
  }
  for (; n > 0; ++p, --n) c = t[0][(c ^ *p) & 0xFF] ^ (c >> 8);
  return ~c;
}

#if defined(__x86_64__)
// The SSE4.2 crc32 instruction computes exactly CRC-32C. Compiled for SSE4.2 on its own (the
// project builds for baseline x86-64) and used only where the CPU reports it.
__attribute__((target("sse4.2"))) uint32_t crc32c_sse42(const uint8_t* p, size_t n, uint32_t crc) {
  uint64_t c = ~crc & 0xFFFFFFFFu;
  for (; n >= 32; p += 32, n -= 32) {
    c = _mm_crc32_u64(c, get<uint64_t>(p));
    c = _mm_crc32_u64(c, get<uint64_t>(p + 8));
    c = _mm_crc32_u64(c, get<uint64_t>(p + 16));
    c = _mm_crc32_u64(c, get<uint64_t>(p + 24));
  }
  for (; n >= 8; p += 8, n -= 8) c = _mm_crc32_u64(c, get<uint64_t>(p));
  auto c32 = uint32_t(c);
  for (; n > 0; ++p, --n) c32 = _mm_crc32_u8(c32, *p);
  return ~c32;
}
bool cpu_has_sse42() {
  static const bool has = __builtin_cpu_supports("sse4.2");
  return has;
}
#endif

// ---- validation shared by writer and reader -----------------------------------------------------

// Why `name` cannot be a section name, or nullopt.
std::optional<std::string> name_problem(std::string_view name) {
  if (name.empty()) return "the name is empty";
  if (name.size() >= kBakeSectionNameBytes)
    return fmt::format("the name has {} characters, at most {} fit", name.size(), kBakeSectionNameBytes - 1);
  for (char ch : name)
    if (ch < 0x21 || ch > 0x7E) return fmt::format("the name has byte 0x{:02x}, expected printable ASCII", uint8_t(ch));
  return std::nullopt;
}

// Why the parameters are inconsistent, or nullopt.
std::optional<std::string> parameters_problem(const BakeParameters& p) {
  if (!(p.vertex_begin <= p.vertex_end && p.vertex_end <= p.vertex_total))
    return fmt::format("vertex range [{}, {}) of {} vertices, expected vertex_begin <= vertex_end <= vertex_total",
                       p.vertex_begin, p.vertex_end, p.vertex_total);
  if (p.padding0 != 0) return fmt::format("padding0 is {}, expected 0", p.padding0);
  for (size_t i = 0; i < std::size(p.reserved); ++i)
    if (p.reserved[i] != 0) return fmt::format("reserved[{}] is 0x{:x}, expected 0", i, p.reserved[i]);
  return std::nullopt;
}

// One parameter as its bits (for the comparison) and as text (for the message).
struct ParameterField {
  const char* name;
  uint64_t bits;
  std::string text;
};
std::vector<ParameterField> parameter_fields(const BakeParameters& p) {
  std::vector<ParameterField> f = {
      {"map_resolution", p.map_resolution, std::to_string(p.map_resolution)},
      {"pca_terms", p.pca_terms, std::to_string(p.pca_terms)},
      {"vertex_begin", p.vertex_begin, std::to_string(p.vertex_begin)},
      {"vertex_end", p.vertex_end, std::to_string(p.vertex_end)},
      {"vertex_total", p.vertex_total, std::to_string(p.vertex_total)},
      {"miss_encoding", p.miss_encoding, std::to_string(p.miss_encoding)},
      {"hemisphere_mapping", p.hemisphere_mapping, std::to_string(p.hemisphere_mapping)},
      {"distance_scale", std::bit_cast<uint32_t>(p.distance_scale), fmt::format("{}", p.distance_scale)},
      {"cube_face_resolution", p.cube_face_resolution, std::to_string(p.cube_face_resolution)},
      {"padding0", p.padding0, std::to_string(p.padding0)},
      {"parameters_hash", p.parameters_hash, fmt::format("0x{:016x}", p.parameters_hash)},
      {"visibility_resolution", p.visibility_resolution, std::to_string(p.visibility_resolution)},
      {"visibility_terms", p.visibility_terms, std::to_string(p.visibility_terms)},
  };
  static const char* const kReservedNames[] = {"reserved[0]", "reserved[1]", "reserved[2]"};
  static_assert(std::size(kReservedNames) == std::size(BakeParameters{}.reserved));
  for (size_t i = 0; i < std::size(p.reserved); ++i)
    f.push_back({kReservedNames[i], p.reserved[i], fmt::format("0x{:x}", p.reserved[i])});
  return f;
}

// The canonical layout: section i starts at the first multiple of 64 at or after the end of the
// table (i = 0) or of section i - 1. Returns the offsets and the file size, nullopt on overflow.
struct Layout {
  std::vector<uint64_t> offsets;
  uint64_t file_size = 0;
};
std::optional<Layout> canonical_layout(const std::vector<uint64_t>& byte_sizes) {
  Layout layout;
  uint64_t cursor = kBakeHeaderBytes + uint64_t(kBakeSectionEntryBytes) * byte_sizes.size();
  for (uint64_t size : byte_sizes) {
    auto offset = align_up(cursor);
    if (!offset) return std::nullopt;
    auto end = checked_add(*offset, size);
    if (!end) return std::nullopt;
    layout.offsets.push_back(*offset);
    cursor = *end;
  }
  layout.file_size = cursor;
  return layout;
}

std::string errno_text(int error) { return std::strerror(error); }

// ---- writing ----------------------------------------------------------------------------------

[[noreturn]] void write_fail(const std::string& path, const std::string& what) {
  throw Error(fmt::format("bake file {}: cannot write it: {}", path, what));
}

// The temporary file: removed on destruction unless it was renamed into place.
class TempFile {
 public:
  explicit TempFile(const std::string& final_path) {
    std::random_device device;
    for (int attempt = 0; attempt < 8; ++attempt) {
      const uint64_t random = (uint64_t(device()) << 32) ^ device();
      path_ = fmt::format("{}.tmp-{}-{:016x}", final_path, ::getpid(), random);
      fd_ = ::open(path_.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
      if (fd_ >= 0) return;
      if (errno != EEXIST) break;
    }
    const int error = errno;
    const std::string folder = std::filesystem::path(final_path).parent_path().string();
    write_fail(final_path, fmt::format("cannot create the temporary file {}: {} (check that the folder '{}' exists and "
                                       "is writable)",
                                       path_, errno_text(error), folder.empty() ? "." : folder));
  }
  ~TempFile() {
    if (fd_ >= 0) ::close(fd_);
    if (!renamed_) ::unlink(path_.c_str());
  }
  TempFile(const TempFile&) = delete;
  TempFile& operator=(const TempFile&) = delete;

  int fd() const { return fd_; }
  const std::string& path() const { return path_; }
  // close(2) reports write errors that were deferred (NFS, quotas): its result counts.
  int close() {
    const int result = ::close(fd_);
    fd_ = -1;
    return result;
  }
  void mark_renamed() { renamed_ = true; }

 private:
  std::string path_;
  int fd_ = -1;
  bool renamed_ = false;
};

void write_all(const std::string& final_path, const TempFile& file, const uint8_t* data, uint64_t size,
               uint64_t& written) {
  while (size > 0) {
    const size_t n = size_t(std::min(size, kIoChunkBytes));
    const ssize_t r = ::write(file.fd(), data, n);
    if (r < 0) {
      if (errno == EINTR) continue;
      const int error = errno;
      write_fail(final_path, fmt::format("writing {} failed after {} bytes: {}", file.path(), written, errno_text(error)));
    }
    data += r;
    size -= uint64_t(r);
    written += uint64_t(r);
  }
}

// Makes the rename itself durable. Best effort: the file is complete and in place already, and a
// rename lost to a power cut leaves the old file or none, which a reader handles.
void sync_folder_of(const std::string& path) {
  const std::string folder = std::filesystem::path(path).parent_path().string();
  const int fd = ::open(folder.empty() ? "." : folder.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) return;
  (void)::fsync(fd);
  ::close(fd);
}

// ---- reading ----------------------------------------------------------------------------------

class Reader {
 public:
  explicit Reader(std::string path) : path_(std::move(path)) {}
  ~Reader() {
    if (fd_ >= 0) ::close(fd_);
  }
  Reader(const Reader&) = delete;
  Reader& operator=(const Reader&) = delete;

  BakeFile read(const BakeExpectation& expectation);

 private:
  [[noreturn]] void fail(BakeFileErrorKind kind, const std::string& section, const std::string& what) const {
    throw BakeFileError(kind, path_, section, what);
  }
  void open_file();
  void read_exact(uint64_t offset, uint8_t* data, uint64_t size, const std::string& section) const;
  std::vector<BakeSection> parse_table(const std::vector<uint8_t>& table, std::vector<uint64_t>& checksums) const;
  void check_expectation(const BakeFile& file, const BakeExpectation& expectation) const;

  std::string path_;
  int fd_ = -1;
  uint64_t file_size_ = 0;
};

void Reader::open_file() {
  // O_NONBLOCK: opening a FIFO would otherwise wait for a writer forever.
  fd_ = ::open(path_.c_str(), O_RDONLY | O_CLOEXEC | O_NONBLOCK);
  if (fd_ < 0) {
    const int error = errno;
    if (error == ENOENT) fail(BakeFileErrorKind::Missing, "", "there is no such file");
    if (error == ENOTDIR) fail(BakeFileErrorKind::Missing, "", "a component of the path is not a folder");
    fail(BakeFileErrorKind::Unreadable, "", fmt::format("cannot open it: {}", errno_text(error)));
  }
  struct stat st {};
  if (::fstat(fd_, &st) != 0) fail(BakeFileErrorKind::Unreadable, "", fmt::format("fstat failed: {}", errno_text(errno)));
  if (S_ISDIR(st.st_mode)) fail(BakeFileErrorKind::Unreadable, "", "it is a folder, expected a bake file");
  if (!S_ISREG(st.st_mode)) fail(BakeFileErrorKind::Unreadable, "", "it is not a regular file (a device, FIFO or socket)");
  file_size_ = uint64_t(st.st_size);
}

void Reader::read_exact(uint64_t offset, uint8_t* data, uint64_t size, const std::string& section) const {
  while (size > 0) {
    const size_t n = size_t(std::min(size, kIoChunkBytes));
    const ssize_t r = ::pread(fd_, data, n, off_t(offset));
    if (r < 0) {
      if (errno == EINTR) continue;
      fail(BakeFileErrorKind::Unreadable, section, fmt::format("reading at byte {} failed: {}", offset, errno_text(errno)));
    }
    if (r == 0)
      fail(BakeFileErrorKind::Corrupt, section,
           fmt::format("the file ended at byte {} while being read (it shrank: is another process writing it?)", offset));
    data += r;
    offset += uint64_t(r);
    size -= uint64_t(r);
  }
}

std::vector<BakeSection> Reader::parse_table(const std::vector<uint8_t>& table, std::vector<uint64_t>& checksums) const {
  const size_t count = table.size() / kBakeSectionEntryBytes;
  std::vector<BakeSection> sections(count);
  std::vector<uint64_t> sizes(count), offsets(count);
  std::set<std::string, std::less<>> names;
  checksums.assign(count, 0);
  for (size_t i = 0; i < count; ++i) {
    const uint8_t* e = table.data() + i * kBakeSectionEntryBytes;
    const std::string entry = fmt::format("#{}", i);
    // 1. The name: NUL-terminated inside its 24 bytes, NUL-padded, printable, unique.
    const auto* name_begin = reinterpret_cast<const char*>(e + kAtName);
    const auto* name_end = std::find(name_begin, name_begin + kBakeSectionNameBytes, '\0');
    if (name_end == name_begin + kBakeSectionNameBytes)
      fail(BakeFileErrorKind::Corrupt, entry, "the section name is not NUL-terminated within its 24 bytes");
    const std::string name(name_begin, name_end);
    if (auto problem = name_problem(name)) fail(BakeFileErrorKind::Corrupt, entry, *problem);
    if (!std::all_of(name_end, name_begin + kBakeSectionNameBytes, [](char c) { return c == '\0'; }))
      fail(BakeFileErrorKind::Corrupt, name, "the bytes after the section name's NUL are not all zero");
    if (!names.insert(name).second) fail(BakeFileErrorKind::Corrupt, name, "two sections have this name");
    // 2. Type, reserved fields, size = element size x rows x columns.
    const auto type = get<uint32_t>(e + kAtType);
    if (!known_type(type))
      fail(BakeFileErrorKind::Corrupt, name, fmt::format("element type {} is unknown, expected 1 to 4 (f32, f16, u32, u8)", type));
    if (const auto r = get<uint32_t>(e + kAtEntryReserved); r != 0)
      fail(BakeFileErrorKind::Corrupt, name, fmt::format("the entry's reserved field is {}, expected 0", r));
    BakeSection& s = sections[i];
    s.name = name;
    s.type = ElementType(type);
    s.rows = get<uint64_t>(e + kAtRows);
    s.columns = get<uint64_t>(e + kAtColumns);
    offsets[i] = get<uint64_t>(e + kAtOffset);
    sizes[i] = get<uint64_t>(e + kAtSize);
    checksums[i] = get<uint64_t>(e + kAtChecksum);
    const auto expected_size = section_bytes(s.type, s.rows, s.columns);
    if (!expected_size)
      fail(BakeFileErrorKind::Corrupt, name,
           fmt::format("{} x {} elements of {} bytes overflow 64 bits", s.rows, s.columns, element_bytes(s.type)));
    if (sizes[i] != *expected_size)
      fail(BakeFileErrorKind::Corrupt, name,
           fmt::format("the size is {} bytes, expected {} for {}", sizes[i], *expected_size,
                       shape_text(s.type, s.rows, s.columns)));
    if (sizes[i] > file_size_)
      fail(BakeFileErrorKind::Corrupt, name,
           fmt::format("the section claims {} bytes, more than the whole file's {}", sizes[i], file_size_));
    if (checksums[i] >> 32)
      fail(BakeFileErrorKind::Corrupt, name, "the checksum's upper 32 bits are not zero (a CRC-32C is 32 bits)");
  }
  // 3. Offsets: exactly the canonical layout, inside the file, which ends with the last section.
  const auto layout = canonical_layout(sizes);
  if (!layout) fail(BakeFileErrorKind::Corrupt, "", "the sections' sizes add up past 2^64 bytes");
  for (size_t i = 0; i < count; ++i) {
    if (offsets[i] != layout->offsets[i])
      fail(BakeFileErrorKind::Corrupt, sections[i].name,
           fmt::format("the data starts at byte {}, expected {} (sections follow the table in order, each at the next "
                       "multiple of {} bytes)",
                       offsets[i], layout->offsets[i], kBakeSectionAlignment));
    if (layout->offsets[i] + sizes[i] > file_size_)
      fail(BakeFileErrorKind::Corrupt, sections[i].name,
           fmt::format("the data [{}, {}) ends past the end of the file at byte {}", layout->offsets[i],
                       layout->offsets[i] + sizes[i], file_size_));
  }
  if (layout->file_size != file_size_)
    fail(BakeFileErrorKind::Corrupt, "",
         fmt::format("the sections end at byte {}, but the file has {} bytes", layout->file_size, file_size_));
  return sections;
}

void Reader::check_expectation(const BakeFile& file, const BakeExpectation& expectation) const {
  if (expectation.geometry_hash && *expectation.geometry_hash != file.header.geometry_hash)
    fail(BakeFileErrorKind::GeometryMismatch, "",
         fmt::format("it was baked for other scene geometry (geometry hash 0x{:016x} in the file, 0x{:016x} for the "
                     "scene now): the scene changed since the bake",
                     file.header.geometry_hash, *expectation.geometry_hash));
  if (expectation.parameters) {
    const auto in_file = parameter_fields(file.header.parameters);
    const auto expected = parameter_fields(*expectation.parameters);
    std::string differences;
    for (size_t i = 0; i < in_file.size(); ++i)
      if (in_file[i].bits != expected[i].bits)
        differences += fmt::format("{}{} is {} in the file, {} expected", differences.empty() ? "" : "; ", in_file[i].name,
                                   in_file[i].text, expected[i].text);
    if (!differences.empty())
      fail(BakeFileErrorKind::ParameterMismatch, "",
           fmt::format("it was baked with other parameters: {}", differences));
  }
  // Every problem with the sections at once, so that one run shows them all.
  std::string problems;
  std::string first_section;
  auto add = [&](const std::string& section, const std::string& what) {
    if (first_section.empty()) first_section = section;
    problems += fmt::format("{}section '{}' {}", problems.empty() ? "" : "; ", section, what);
  };
  for (const auto& want : expectation.sections) {
    const BakeSection* s = file.find_section(want.name);
    const std::string wanted_shape =
        fmt::format("{}{} {} x {}", to_string(want.type), want.f16_accepted && want.type == ElementType::F32 ? " (or f16)" : "",
                    want.rows ? std::to_string(*want.rows) : "any", want.columns ? std::to_string(*want.columns) : "any");
    if (!s) {
      add(want.name, fmt::format("is missing (expected {})", wanted_shape));
      continue;
    }
    const bool type_ok = s->type == want.type || (want.f16_accepted && want.type == ElementType::F32 && s->type == ElementType::F16);
    const bool rows_ok = !want.rows || *want.rows == s->rows;
    const bool columns_ok = !want.columns || *want.columns == s->columns;
    if (!type_ok || !rows_ok || !columns_ok)
      add(want.name, fmt::format("is {}, expected {}", shape_text(s->type, s->rows, s->columns), wanted_shape));
  }
  if (!problems.empty()) {
    std::string present;
    for (const auto& s : file.sections) present += fmt::format("{}{}", present.empty() ? "" : ", ", s.name);
    fail(BakeFileErrorKind::SectionMismatch, expectation.sections.size() == 1 ? first_section : "",
         fmt::format("{} (the file has: {})", problems, present.empty() ? "no sections" : present));
  }
}

BakeFile Reader::read(const BakeExpectation& expectation) {
  open_file();
  // 1. Magic and version first: another version may lay out the rest of its header differently.
  std::vector<uint8_t> header(kBakeHeaderBytes, 0);
  const uint64_t head_bytes = std::min<uint64_t>(file_size_, kBakeHeaderBytes);
  read_exact(0, header.data(), head_bytes, "");
  const size_t magic_bytes = size_t(std::min<uint64_t>(head_bytes, kBakeMagic.size()));
  if (file_size_ == 0) fail(BakeFileErrorKind::Corrupt, "", "the file is empty (a bake that never wrote its data?)");
  if (std::memcmp(header.data() + kAtMagic, kBakeMagic.data(), magic_bytes) != 0)
    fail(BakeFileErrorKind::Corrupt, "", "it is not a bake file (it does not start with \"SGBBAKE\")");
  if (head_bytes >= kAtVersion + 4) {
    const auto version = get<uint32_t>(header.data() + kAtVersion);
    if (version != kBakeFormatVersion)
      fail(BakeFileErrorKind::VersionMismatch, "",
           fmt::format("it has format version {}, this build of sgbounce reads version {} ({} build wrote it, or the "
                       "file is damaged)",
                       version, kBakeFormatVersion, version > kBakeFormatVersion ? "a newer" : "an older"));
  }
  if (file_size_ < kBakeHeaderBytes)
    fail(BakeFileErrorKind::Corrupt, "",
         fmt::format("it is truncated: {} bytes, shorter than the {}-byte header", file_size_, kBakeHeaderBytes));
  if (const auto size = get<uint32_t>(header.data() + kAtHeaderSize); size != kBakeHeaderBytes)
    fail(BakeFileErrorKind::Corrupt, "", fmt::format("the header size is {}, expected {} for version {}", size,
                                                     kBakeHeaderBytes, kBakeFormatVersion));
  // 2. The section table, then the checksum over header and table.
  const auto count = get<uint32_t>(header.data() + kAtSectionCount);
  if (count > kBakeMaxSections)
    fail(BakeFileErrorKind::Corrupt, "", fmt::format("it has {} sections, at most {} are allowed", count, kBakeMaxSections));
  const uint64_t table_bytes = uint64_t(count) * kBakeSectionEntryBytes;
  if (file_size_ < kBakeHeaderBytes + table_bytes)
    fail(BakeFileErrorKind::Corrupt, "",
         fmt::format("it is truncated: {} bytes, shorter than its header and table of {} sections ({} bytes)", file_size_,
                     count, kBakeHeaderBytes + table_bytes));
  std::vector<uint8_t> table(table_bytes);
  read_exact(kBakeHeaderBytes, table.data(), table_bytes, "");
  const auto stored_checksum = get<uint32_t>(header.data() + kAtHeaderChecksum);
  put<uint32_t>(header, kAtHeaderChecksum, 0);
  const uint32_t checksum = crc32c(table, crc32c(header));
  if (checksum != stored_checksum)
    fail(BakeFileErrorKind::Corrupt, "",
         fmt::format("the header checksum is 0x{:08x}, but header and section table give 0x{:08x}: the header is damaged",
                     stored_checksum, checksum));
  const auto recorded_size = get<uint64_t>(header.data() + kAtFileSize);
  if (recorded_size > file_size_)
    fail(BakeFileErrorKind::Corrupt, "",
         fmt::format("it is truncated: {} bytes of the {} its header records", file_size_, recorded_size));
  if (recorded_size < file_size_)
    fail(BakeFileErrorKind::Corrupt, "",
         fmt::format("it has {} bytes, {} more than its header records ({})", file_size_, file_size_ - recorded_size,
                     recorded_size));
  BakeFile file;
  file.path = path_;
  file.header.geometry_hash = get<uint64_t>(header.data() + kAtGeometryHash);
  std::memcpy(&file.header.parameters, header.data() + kAtParameters, sizeof(BakeParameters));
  if (auto problem = parameters_problem(file.header.parameters))
    fail(BakeFileErrorKind::Corrupt, "", fmt::format("the bake parameters are inconsistent: {}", *problem));
  // 3. The table entries, against the real file size.
  std::vector<uint64_t> checksums;
  file.sections = parse_table(table, checksums);
  // 4. What the caller needs, before reading any data.
  check_expectation(file, expectation);
  // 5. The data: zero gaps, then each section's checksum.
  uint64_t cursor = kBakeHeaderBytes + table_bytes;
  for (size_t i = 0; i < file.sections.size(); ++i) {
    BakeSection& s = file.sections[i];
    const uint64_t offset = *align_up(cursor);  // parse_table checked it
    std::array<uint8_t, kBakeSectionAlignment> gap{};
    read_exact(cursor, gap.data(), offset - cursor, s.name);
    if (!std::all_of(gap.begin(), gap.begin() + (offset - cursor), [](uint8_t b) { return b == 0; }))
      fail(BakeFileErrorKind::Corrupt, s.name,
           fmt::format("the padding bytes [{}, {}) before the section are not all zero", cursor, offset));
    const uint64_t size = *section_bytes(s.type, s.rows, s.columns);
    s.bytes.resize(size_t(size));  // size <= file_size_ (parse_table)
    read_exact(offset, s.bytes.data(), size, s.name);
    const uint32_t data_checksum = crc32c(s.bytes);
    if (data_checksum != checksums[i])
      fail(BakeFileErrorKind::Corrupt, s.name,
           fmt::format("the data's checksum is 0x{:08x}, the table records 0x{:08x}: the data is damaged", data_checksum,
                       checksums[i]));
    cursor = offset + size;
  }
  return file;
}

}  // namespace

// ---- public functions ------------------------------------------------------------------------------

uint32_t element_bytes(ElementType type) {
  switch (type) {
    case ElementType::F32: return 4;
    case ElementType::F16: return 2;
    case ElementType::U32: return 4;
    case ElementType::U8: return 1;
  }
  throw Error(fmt::format("bake file: element type {} is unknown", uint32_t(type)));
}

std::string_view to_string(ElementType type) {
  switch (type) {
    case ElementType::F32: return "f32";
    case ElementType::F16: return "f16";
    case ElementType::U32: return "u32";
    case ElementType::U8: return "u8";
  }
  return "unknown";
}

std::string_view to_string(BakeFileErrorKind kind) {
  switch (kind) {
    case BakeFileErrorKind::Missing: return "missing";
    case BakeFileErrorKind::Unreadable: return "unreadable";
    case BakeFileErrorKind::Corrupt: return "corrupt";
    case BakeFileErrorKind::VersionMismatch: return "version mismatch";
    case BakeFileErrorKind::GeometryMismatch: return "geometry mismatch";
    case BakeFileErrorKind::ParameterMismatch: return "parameter mismatch";
    case BakeFileErrorKind::SectionMismatch: return "section mismatch";
  }
  return "unknown";
}

std::string to_string(const BakeParameters& parameters) {
  std::string text;
  for (const auto& f : parameter_fields(parameters)) text += fmt::format("{}{}={}", text.empty() ? "" : ", ", f.name, f.text);
  return text;
}

namespace {
std::string what_to_do(BakeFileErrorKind kind) {
  switch (kind) {
    case BakeFileErrorKind::Missing: return "Run `bake` to create it; `render` bakes automatically.";
    case BakeFileErrorKind::Unreadable: return "Check the path and its permissions.";
    default: return "Delete the file or run `bake` again; `render` re-bakes automatically.";
  }
}
}  // namespace

BakeFileError::BakeFileError(BakeFileErrorKind kind, std::string path, std::string section, const std::string& detail)
    : InputError(fmt::format("bake file {}{}: {}. {}", path, section.empty() ? "" : fmt::format(", section '{}'", section),
                             detail, what_to_do(kind))),
      kind_(kind),
      path_(std::move(path)),
      section_(std::move(section)) {}

std::optional<uint16_t> float16_from_float(float value) {
  const auto x = std::bit_cast<uint32_t>(value);
  const auto sign = uint16_t((x >> 16) & 0x8000u);
  const uint32_t a = x & 0x7FFFFFFFu;
  // 65520 is halfway between 65504 and 2^16; it ties to even, which is infinity. This also
  // catches infinities and NaNs.
  if (a >= 0x477FF000u) return std::nullopt;
  if (a >= 0x38800000u) {  // >= 2^-14: a normal float16. Rebias the exponent (127 - 15 = 112).
    const uint32_t e = a - (112u << 23);
    uint32_t h = e >> 13;
    const uint32_t rest = e & 0x1FFFu;
    if (rest > 0x1000u || (rest == 0x1000u && (h & 1u))) ++h;  // a carry into the exponent is right
    return uint16_t(sign | h);
  }
  // A float16 subnormal (units of 2^-24) or zero. Below 2^-25 everything rounds to zero.
  const uint32_t exponent = a >> 23;
  if (exponent < 102) return sign;
  const uint32_t mantissa = (a & 0x7FFFFFu) | 0x800000u;
  const uint32_t shift = 126 - exponent;  // 14 to 24: value / 2^-24 = mantissa / 2^shift
  uint32_t h = mantissa >> shift;
  const uint32_t rest = mantissa & ((1u << shift) - 1);
  const uint32_t half = 1u << (shift - 1);
  if (rest > half || (rest == half && (h & 1u))) ++h;  // 0x400 is the smallest normal: right too
  return uint16_t(sign | h);
}

float float_from_float16(uint16_t bits) {
  const uint32_t sign = uint32_t(bits & 0x8000u) << 16;
  const uint32_t exponent = (bits >> 10) & 0x1Fu;
  const uint32_t mantissa = bits & 0x3FFu;
  if (exponent == 0x1F) return std::bit_cast<float>(sign | 0x7F800000u | (mantissa << 13));
  if (exponent == 0) {
    const float v = float(mantissa) * 0x1p-24f;  // exact: at most 11 significant bits
    return sign ? -v : v;
  }
  return std::bit_cast<float>(sign | ((exponent + 112) << 23) | (mantissa << 13));
}

uint32_t crc32c(std::span<const uint8_t> bytes, uint32_t crc) {
#if defined(__x86_64__)
  if (cpu_has_sse42()) return crc32c_sse42(bytes.data(), bytes.size(), crc);
#endif
  return crc32c_slice8(bytes.data(), bytes.size(), crc);
}

uint32_t detail::crc32c_portable(std::span<const uint8_t> bytes, uint32_t crc) {
  return crc32c_slice8(bytes.data(), bytes.size(), crc);
}

namespace {
void check_element_count(const std::string& name, size_t count, uint64_t rows, uint64_t columns) {
  const auto expected = checked_mul(rows, columns);
  if (!expected || *expected != count)
    throw Error(fmt::format("bake section '{}': {} values for {} x {} elements", name, count, rows, columns));
}
}  // namespace

BakeSection make_float_section(std::string name, ElementType storage, std::span<const float> values, uint64_t rows,
                               uint64_t columns) {
  check_element_count(name, values.size(), rows, columns);
  BakeSection s{std::move(name), storage, rows, columns, {}};
  if (storage == ElementType::F32) {
    s.bytes.resize(values.size_bytes());
    if (!values.empty()) std::memcpy(s.bytes.data(), values.data(), values.size_bytes());
    return s;
  }
  if (storage != ElementType::F16)
    throw Error(fmt::format("bake section '{}': floats are stored as f32 or f16, not {}", s.name, to_string(storage)));
  s.bytes.resize(values.size() * 2);
  for (size_t i = 0; i < values.size(); ++i) {
    const auto h = float16_from_float(values[i]);
    if (!h)
      throw Error(fmt::format("bake section '{}': element {} (row {}, column {}) is {}, {}; store the section as f32 or "
                              "rescale it",
                              s.name, i, i / columns, i % columns, values[i],
                              std::isfinite(values[i]) ? "beyond float16's largest finite value 65504" : "not finite"));
    std::memcpy(s.bytes.data() + 2 * i, &*h, 2);
  }
  return s;
}

BakeSection make_u32_section(std::string name, std::span<const uint32_t> values, uint64_t rows, uint64_t columns) {
  check_element_count(name, values.size(), rows, columns);
  BakeSection s{std::move(name), ElementType::U32, rows, columns, std::vector<uint8_t>(values.size_bytes())};
  if (!values.empty()) std::memcpy(s.bytes.data(), values.data(), values.size_bytes());
  return s;
}

BakeSection make_u8_section(std::string name, std::span<const uint8_t> values, uint64_t rows, uint64_t columns) {
  check_element_count(name, values.size(), rows, columns);
  return BakeSection{std::move(name), ElementType::U8, rows, columns, std::vector<uint8_t>(values.begin(), values.end())};
}

std::vector<float> section_floats(const BakeSection& section) {
  if (section.type == ElementType::F32) {
    std::vector<float> values(section.bytes.size() / 4);
    if (!values.empty()) std::memcpy(values.data(), section.bytes.data(), values.size() * 4);
    return values;
  }
  if (section.type == ElementType::F16) {
    std::vector<float> values(section.bytes.size() / 2);
    for (size_t i = 0; i < values.size(); ++i) values[i] = float_from_float16(get<uint16_t>(section.bytes.data() + 2 * i));
    return values;
  }
  throw Error(fmt::format("bake section '{}' holds {}, not floats", section.name, to_string(section.type)));
}

std::vector<uint32_t> section_u32s(const BakeSection& section) {
  if (section.type != ElementType::U32)
    throw Error(fmt::format("bake section '{}' holds {}, not u32", section.name, to_string(section.type)));
  std::vector<uint32_t> values(section.bytes.size() / 4);
  if (!values.empty()) std::memcpy(values.data(), section.bytes.data(), values.size() * 4);
  return values;
}

const BakeSection* BakeFile::find_section(std::string_view name) const {
  for (const auto& s : sections)
    if (s.name == name) return &s;
  return nullptr;
}

const BakeSection& BakeFile::section(std::string_view name) const {
  if (const BakeSection* s = find_section(name)) return *s;
  std::string present;
  for (const auto& s : sections) present += fmt::format("{}{}", present.empty() ? "" : ", ", s.name);
  throw BakeFileError(BakeFileErrorKind::SectionMismatch, path, std::string(name),
                      fmt::format("there is no such section (the file has: {})", present.empty() ? "no sections" : present));
}

void write_bake_file(const std::string& path, const BakeFileHeader& header, const std::vector<BakeSection>& sections) {
  detail::write_bake_file(path, header, sections, {});
}

void detail::write_bake_file(const std::string& path, const BakeFileHeader& header,
                             const std::vector<BakeSection>& sections, const WriteObserver& observer) {
  // 1. Validate: anything wrong here is the caller's bug, and nothing has touched the disk yet.
  if (sections.size() > kBakeMaxSections)
    write_fail(path, fmt::format("{} sections, at most {} are allowed", sections.size(), kBakeMaxSections));
  if (auto problem = parameters_problem(header.parameters))
    write_fail(path, fmt::format("the bake parameters are inconsistent: {}", *problem));
  std::set<std::string, std::less<>> names;
  std::vector<uint64_t> sizes;
  for (const auto& s : sections) {
    if (auto problem = name_problem(s.name)) write_fail(path, fmt::format("section '{}': {}", s.name, *problem));
    if (!names.insert(s.name).second) write_fail(path, fmt::format("two sections are named '{}'", s.name));
    if (!known_type(uint32_t(s.type)))
      write_fail(path, fmt::format("section '{}': element type {} is unknown", s.name, uint32_t(s.type)));
    const auto expected = section_bytes(s.type, s.rows, s.columns);
    if (!expected || *expected != s.bytes.size())
      write_fail(path, fmt::format("section '{}': {} bytes for {} (expected {})", s.name, s.bytes.size(),
                                   shape_text(s.type, s.rows, s.columns),
                                   expected ? std::to_string(*expected) : std::string("more than 2^64")));
    sizes.push_back(s.bytes.size());
  }
  // 2. Layout, checksums, header and table.
  const auto layout = canonical_layout(sizes);
  if (!layout) write_fail(path, "the sections add up past 2^64 bytes");
  const uint64_t table_end = kBakeHeaderBytes + uint64_t(kBakeSectionEntryBytes) * sections.size();
  std::vector<uint8_t> head(size_t(table_end), 0);
  std::memcpy(head.data() + kAtMagic, kBakeMagic.data(), kBakeMagic.size());
  put<uint32_t>(head, kAtVersion, kBakeFormatVersion);
  put<uint32_t>(head, kAtHeaderSize, kBakeHeaderBytes);
  put<uint64_t>(head, kAtFileSize, layout->file_size);
  put<uint64_t>(head, kAtGeometryHash, header.geometry_hash);
  put<BakeParameters>(head, kAtParameters, header.parameters);
  put<uint32_t>(head, kAtSectionCount, uint32_t(sections.size()));
  for (size_t i = 0; i < sections.size(); ++i) {
    const BakeSection& s = sections[i];
    const size_t e = kBakeHeaderBytes + i * kBakeSectionEntryBytes;
    std::memcpy(head.data() + e + kAtName, s.name.data(), s.name.size());  // the rest stays NUL
    put<uint32_t>(head, e + kAtType, uint32_t(s.type));
    put<uint64_t>(head, e + kAtOffset, layout->offsets[i]);
    put<uint64_t>(head, e + kAtSize, sizes[i]);
    put<uint64_t>(head, e + kAtRows, s.rows);
    put<uint64_t>(head, e + kAtColumns, s.columns);
    put<uint64_t>(head, e + kAtChecksum, uint64_t(crc32c(s.bytes)));
  }
  put<uint32_t>(head, kAtHeaderChecksum, crc32c(head));  // computed with the field still zero
  // 3. The temporary file: write, fsync, close, rename.
  TempFile temp(path);
  uint64_t written = 0;
  if (observer) observer(WriteStage::TempOpened, written);
  write_all(path, temp, head.data(), head.size(), written);
  if (observer) observer(WriteStage::TableWritten, written);
  static constexpr std::array<uint8_t, kBakeSectionAlignment> kZeros{};
  for (size_t i = 0; i < sections.size(); ++i) {
    write_all(path, temp, kZeros.data(), layout->offsets[i] - written, written);
    write_all(path, temp, sections[i].bytes.data(), sizes[i], written);
    if (observer) observer(WriteStage::SectionWritten, written);
  }
  if (::fsync(temp.fd()) != 0) write_fail(path, fmt::format("fsync of {} failed: {}", temp.path(), errno_text(errno)));
  if (temp.close() != 0) write_fail(path, fmt::format("closing {} failed: {}", temp.path(), errno_text(errno)));
  if (observer) observer(WriteStage::Flushed, written);
  if (::rename(temp.path().c_str(), path.c_str()) != 0)
    write_fail(path, fmt::format("renaming {} to it failed: {}", temp.path(), errno_text(errno)));
  temp.mark_renamed();
  sync_folder_of(path);
  if (observer) observer(WriteStage::Renamed, written);
}

BakeFile read_bake_file(const std::string& path, const BakeExpectation& expectation) {
  return Reader(path).read(expectation);
}

}  // namespace sgb::bake
