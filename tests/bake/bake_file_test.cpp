// The bake file (bake/bake_file.h): round trips, the documented layout, expectations, and every
// way a file can go bad on disk (truncation at every byte, every single-bit flip, crafted tables,
// huge claims, crashes at every stage of a write, write errors).
#include "bake/bake_file.h"

#include <fcntl.h>
#include <fmt/format.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <bit>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>

#include "support/test_helpers.h"

namespace sgb::bake {
namespace {

namespace fs = std::filesystem;
using sgb::test::thrown_message;

// Offsets as bake_file.h documents them: the tests check the documented format, not the code's constants.
constexpr size_t kAtVersion = 8;
constexpr size_t kAtHeaderSize = 12;
constexpr size_t kAtFileSize = 16;
constexpr size_t kAtGeometryHash = 24;
constexpr size_t kAtParameters = 32;
constexpr size_t kAtSectionCount = 112;
constexpr size_t kAtHeaderChecksum = 116;
constexpr size_t kTable = 120;
constexpr size_t kEntry = 72;
constexpr size_t kAtType = 24, kAtReserved = 28, kAtOffset = 32, kAtSize = 40, kAtRows = 48, kAtColumns = 56,
                 kAtChecksum = 64;

std::vector<uint8_t> read_bytes(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::vector<uint8_t>(std::istreambuf_iterator<char>(in), {});
}
void write_bytes(const fs::path& path, std::span<const uint8_t> bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(bytes.data()), std::streamsize(bytes.size()));
  ASSERT_TRUE(out.good()) << path;
}
template <class T>
T get(const std::vector<uint8_t>& b, size_t at) {
  T v;
  std::memcpy(&v, b.data() + at, sizeof v);
  return v;
}
template <class T>
void put(std::vector<uint8_t>& b, size_t at, T v) {
  std::memcpy(b.data() + at, &v, sizeof v);
}
// After editing header or table bytes: recompute the header checksum, so that the reader gets past
// it and meets the edit itself.
void fix_header_checksum(std::vector<uint8_t>& b) {
  const size_t count = get<uint32_t>(b, kAtSectionCount);
  put<uint32_t>(b, kAtHeaderChecksum, 0);
  put<uint32_t>(b, kAtHeaderChecksum, crc32c(std::span(b.data(), std::min(b.size(), kTable + kEntry * count))));
}

BakeParameters test_parameters() {
  BakeParameters p;
  p.map_resolution = 16;
  p.pca_terms = 4;
  p.vertex_begin = 10;
  p.vertex_end = 12;
  p.vertex_total = 40;
  p.miss_encoding = 1;
  p.hemisphere_mapping = 2;
  p.distance_scale = 3.25f;
  p.cube_face_resolution = 32;
  p.parameters_hash = 0x0123456789ABCDEFull;
  return p;
}
BakeFileHeader test_header() { return {0xFEEDFACECAFEBEEFull, test_parameters()}; }

// Three small sections (f32 2x3, f16 1x5, u32 1x2): a 520-byte file with gaps before every section.
std::vector<BakeSection> small_sections() {
  const std::vector<float> mean = {1.0f, -2.5f, 3.0e7f, 0.0f, 1e-30f, -0.0f};
  const std::vector<float> coefficients = {0.5f, -1.0f, 65504.0f, 0x1p-24f, 0.1f};
  const std::vector<uint32_t> visibility = {0xFFFFFFFFu, 7u};
  return {make_float_section("pca-mean", ElementType::F32, mean, 2, 3),
          make_float_section("pca-coefficients", ElementType::F16, coefficients, 1, 5),
          make_u32_section("visibility", visibility, 1, 2)};
}

BakeFileErrorKind error_kind(const fs::path& path, const BakeExpectation& expectation = {}) {
  try {
    read_bake_file(path.string(), expectation);
  } catch (const BakeFileError& e) {
    return e.kind();
  }
  ADD_FAILURE() << path << ": expected a BakeFileError, the file was accepted";
  return BakeFileErrorKind::Missing;
}

bool same_bits(const BakeParameters& a, const BakeParameters& b) { return std::memcmp(&a, &b, sizeof a) == 0; }

// Runs f in a forked child (it ends the child itself, else the child exits with 0) and returns the
// wait status. A plain fork rather than a gtest death test: the binary already has threads (thread
// pools that libraries linked through sgb_engine start at load time), which makes gtest warn on
// every death test; the child only allocates and makes system calls, which stay safe across fork.
template <class F>
int wait_status_of_child(F&& f) {
  const pid_t pid = ::fork();
  if (pid == 0) {
    try {
      f();
    } catch (...) {
      ::_exit(100);
    }
    ::_exit(0);
  }
  int status = 0;
  if (pid < 0 || ::waitpid(pid, &status, 0) != pid) ADD_FAILURE() << "fork/waitpid failed: " << std::strerror(errno);
  return status;
}

class BakeFileTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = fs::temp_directory_path() / fmt::format("sgb-bake-file-test-{}-{}", ::getpid(), info->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override {
    std::error_code ec;
    fs::permissions(dir_, fs::perms::owner_all, fs::perm_options::add, ec);
    fs::remove_all(dir_, ec);
  }
  std::string file(const std::string& name) const { return (dir_ / name).string(); }
  std::vector<std::string> entries() const {
    std::vector<std::string> names;
    for (const auto& e : fs::directory_iterator(dir_)) names.push_back(e.path().filename().string());
    std::sort(names.begin(), names.end());
    return names;
  }
  // A valid small file's bytes.
  std::vector<uint8_t> small_file_bytes() {
    const std::string path = file("small.bake");
    write_bake_file(path, test_header(), small_sections());
    return read_bytes(path);
  }
  fs::path dir_;
};

// ---- the checksum ---------------------------------------------------------------------------------

TEST(Crc32c, MatchesTheStandardCheckValues) {
  // The CRC catalogue's check value, and the iSCSI test vectors of RFC 3720, appendix B.4.
  const std::string nine = "123456789";
  const std::span<const uint8_t> nine_bytes(reinterpret_cast<const uint8_t*>(nine.data()), nine.size());
  std::vector<uint8_t> zeros(32, 0), ones(32, 0xFF), up(32), down(32);
  for (int i = 0; i < 32; ++i) up[i] = uint8_t(i), down[i] = uint8_t(31 - i);
  for (auto f : {&crc32c, &detail::crc32c_portable}) {
    EXPECT_EQ(f(nine_bytes, 0), 0xE3069283u);
    EXPECT_EQ(f(zeros, 0), 0x8A9136AAu);
    EXPECT_EQ(f(ones, 0), 0x62A8AB43u);
    EXPECT_EQ(f(up, 0), 0x46DD794Eu);
    EXPECT_EQ(f(down, 0), 0x113FDB5Cu);
    EXPECT_EQ(f({}, 0), 0u);
  }
}

TEST(Crc32c, FastPathAgreesWithThePortableOneAndChains) {
  std::mt19937 rng(7);
  std::vector<uint8_t> data(1 << 16);
  for (auto& b : data) b = uint8_t(rng());
  for (size_t offset = 0; offset < 8; ++offset)
    for (size_t n = 0; n < 300; ++n) {
      const std::span<const uint8_t> s(data.data() + offset, n);
      ASSERT_EQ(crc32c(s), detail::crc32c_portable(s)) << "offset " << offset << ", " << n << " bytes";
    }
  EXPECT_EQ(crc32c(data), detail::crc32c_portable(data));
  const std::span<const uint8_t> all(data);
  EXPECT_EQ(crc32c(all.subspan(1001), crc32c(all.first(1001))), crc32c(all));
  EXPECT_EQ(detail::crc32c_portable(all.subspan(13), detail::crc32c_portable(all.first(13))), crc32c(all));
}

// ---- float16 ------------------------------------------------------------------------------------

TEST(Float16, KnownValuesRoundToNearestEven) {
  struct Case {
    float value;
    uint16_t bits;
  };
  const Case cases[] = {
      {0.0f, 0x0000},
      {-0.0f, 0x8000},
      {1.0f, 0x3C00},
      {-2.0f, 0xC000},
      {0.1f, 0x2E66},
      {1.0f / 3.0f, 0x3555},
      {65504.0f, 0x7BFF},               // the largest finite float16
      {65519.996f, 0x7BFF},             // just below the halfway point to 2^16
      {-65504.0f, 0xFBFF},
      {0x1p-14f, 0x0400},               // the smallest normal
      {0x1p-24f, 0x0001},               // the smallest subnormal
      {1023 * 0x1p-24f, 0x03FF},        // the largest subnormal
      {0x1p-25f, 0x0000},               // halfway between 0 and 2^-24: ties to even (0)
      {0x1.8p-25f, 0x0001},             // above halfway: up
      {3 * 0x1p-25f, 0x0002},           // 1.5 units: ties to even (2)
      {0x1p-26f, 0x0000},
      {1e-30f, 0x0000},
      {-1e-30f, 0x8000},
      {1.0f + 0x1p-11f, 0x3C00},        // halfway between 1 and 1 + 2^-10: ties to even (1)
      {1.0f + 3 * 0x1p-11f, 0x3C02},    // halfway between 0x3C01 and 0x3C02: ties to even
      {0x1.ffcp-15f, 0x0400},           // rounds up from the largest subnormal into the normals
      {2047.5f, 0x6800},                // carry through the mantissa into the exponent: 2048
  };
  for (const auto& c : cases) {
    const auto bits = float16_from_float(c.value);
    ASSERT_TRUE(bits.has_value()) << c.value;
    EXPECT_EQ(*bits, c.bits) << fmt::format("{} gave 0x{:04x}, expected 0x{:04x}", c.value, *bits, c.bits);
  }
  EXPECT_EQ(float_from_float16(0x7BFF), 65504.0f);
  EXPECT_EQ(float_from_float16(0x0001), 0x1p-24f);
  EXPECT_EQ(std::bit_cast<uint32_t>(float_from_float16(0x8000)), 0x80000000u);
  EXPECT_TRUE(std::isinf(float_from_float16(0x7C00)));
  EXPECT_TRUE(std::isnan(float_from_float16(0x7E00)));
}

TEST(Float16, OverflowAndNonFiniteValuesAreRefused) {
  for (float v : {65520.0f, -65520.0f, 70000.0f, 1e30f, std::numeric_limits<float>::infinity(),
                  -std::numeric_limits<float>::infinity(), std::numeric_limits<float>::quiet_NaN()})
    EXPECT_FALSE(float16_from_float(v).has_value()) << v;
  const std::vector<float> values = {1.0f, 2.0f, 3.0f, 70000.0f};
  const std::string message = thrown_message<Error>([&] { make_float_section("too-big", ElementType::F16, values, 2, 2); });
  EXPECT_NE(message.find("'too-big'"), std::string::npos) << message;
  EXPECT_NE(message.find("element 3 (row 1, column 1)"), std::string::npos) << message;
  EXPECT_NE(message.find("65504"), std::string::npos) << message;
  const std::vector<float> nan = {std::numeric_limits<float>::quiet_NaN()};
  EXPECT_NE(thrown_message<Error>([&] { make_float_section("nan", ElementType::F16, nan, 1, 1); }).find("not finite"),
            std::string::npos);
}

TEST(Float16, EveryFiniteValueRoundTripsExactly) {
  for (uint32_t bits = 0; bits < 0x10000; ++bits) {
    const float f = float_from_float16(uint16_t(bits));
    if (!std::isfinite(f)) continue;
    const auto back = float16_from_float(f);
    ASSERT_TRUE(back.has_value()) << bits;
    ASSERT_EQ(*back, bits) << fmt::format("0x{:04x} -> {} -> 0x{:04x}", bits, f, *back);
  }
}

#if defined(__FLT16_MAX__)
// GCC's _Float16 conversion (IEEE round to nearest even) is an independent reference.
TEST(Float16, AgreesWithTheCompilersConversion) {
  std::mt19937 rng(3);
  for (int i = 0; i < 2'000'000; ++i) {
    // Random bit patterns over the exponents that matter: subnormal to overflowing float16s.
    const uint32_t exponent = 95 + rng() % 50;  // 2^-32 .. 2^17
    const uint32_t bits = (rng() & 0x80000000u) | (exponent << 23) | (rng() & 0x7FFFFFu);
    const float f = std::bit_cast<float>(bits);
    const auto mine = float16_from_float(f);
    const auto reference = std::bit_cast<uint16_t>(static_cast<_Float16>(f));
    if ((reference & 0x7C00) == 0x7C00) {
      ASSERT_FALSE(mine.has_value()) << f;
    } else {
      ASSERT_TRUE(mine.has_value()) << f;
      ASSERT_EQ(*mine, reference) << fmt::format("{:a}", f);
    }
  }
}
#endif

// ---- round trips and the documented layout --------------------------------------------------------

TEST_F(BakeFileTest, RoundTripsEverySectionType) {
  std::vector<BakeSection> sections = small_sections();
  const std::vector<uint8_t> mask = {0, 1, 2, 255};
  sections.push_back(make_u8_section("visibility-mask", mask, 2, 2));
  sections.push_back(make_float_section("empty", ElementType::F32, {}, 0, 16));
  std::vector<float> big(100'000);
  for (size_t i = 0; i < big.size(); ++i) big[i] = std::sin(float(i));
  sections.push_back(make_float_section("pca-eigenvectors", ElementType::F32, big, 4, 25'000));
  const std::string path = file("a.bake");
  write_bake_file(path, test_header(), sections);

  const BakeFile f = read_bake_file(path);
  EXPECT_EQ(f.path, path);
  EXPECT_EQ(f.header.geometry_hash, test_header().geometry_hash);
  EXPECT_TRUE(same_bits(f.header.parameters, test_parameters()));
  EXPECT_NE(to_string(f.header.parameters).find("pca_terms=4, vertex_begin=10"), std::string::npos);
  ASSERT_EQ(f.sections.size(), sections.size());
  for (size_t i = 0; i < sections.size(); ++i) EXPECT_EQ(f.sections[i], sections[i]) << sections[i].name;

  const std::vector<float> mean = section_floats(f.section("pca-mean"));
  EXPECT_EQ(mean, (std::vector<float>{1.0f, -2.5f, 3.0e7f, 0.0f, 1e-30f, -0.0f}));
  EXPECT_EQ(section_floats(f.section("pca-coefficients")), (std::vector<float>{0.5f, -1.0f, 65504.0f, 0x1p-24f, 0.0999755859375f}));
  EXPECT_EQ(section_u32s(f.section("visibility")), (std::vector<uint32_t>{0xFFFFFFFFu, 7u}));
  EXPECT_EQ(f.section("visibility-mask").bytes, mask);
  EXPECT_EQ(section_floats(f.section("pca-eigenvectors")), big);
  EXPECT_EQ(f.find_section("nope"), nullptr);
  EXPECT_THROW(section_floats(f.section("visibility")), Error);

  try {
    (void)f.section("pca-variance");
    ADD_FAILURE() << "expected an error";
  } catch (const BakeFileError& e) {
    EXPECT_EQ(e.kind(), BakeFileErrorKind::SectionMismatch);
    EXPECT_EQ(e.section(), "pca-variance");
    EXPECT_NE(std::string(e.what()).find("pca-mean, pca-coefficients"), std::string::npos) << e.what();
  }
}

TEST_F(BakeFileTest, BytesAreLaidOutAsDocumented) {
  const std::vector<uint8_t> b = small_file_bytes();
  ASSERT_EQ(b.size(), 520u);  // 120 + 3 x 72 = 336 -> 384 + 24 = 408 -> 448 + 10 = 458 -> 512 + 8 = 520
  EXPECT_EQ(std::memcmp(b.data(), "SGBBAKE\0", 8), 0);
  EXPECT_EQ(get<uint32_t>(b, kAtVersion), kBakeFormatVersion);
  EXPECT_EQ(get<uint32_t>(b, kAtHeaderSize), 120u);
  EXPECT_EQ(get<uint64_t>(b, kAtFileSize), 520u);
  EXPECT_EQ(get<uint64_t>(b, kAtGeometryHash), 0xFEEDFACECAFEBEEFull);
  EXPECT_EQ(get<uint32_t>(b, kAtParameters + 0), 16u);  // map_resolution
  EXPECT_EQ(get<float>(b, kAtParameters + 28), 3.25f);  // distance_scale
  EXPECT_EQ(get<uint64_t>(b, kAtParameters + 40), 0x0123456789ABCDEFull);
  EXPECT_EQ(get<uint32_t>(b, kAtSectionCount), 3u);
  const uint64_t offsets[] = {384, 448, 512}, sizes[] = {24, 10, 8};
  const uint32_t types[] = {1, 2, 3};
  for (size_t i = 0; i < 3; ++i) {
    const size_t e = kTable + kEntry * i;
    EXPECT_EQ(get<uint32_t>(b, e + kAtType), types[i]);
    EXPECT_EQ(get<uint64_t>(b, e + kAtOffset), offsets[i]);
    EXPECT_EQ(get<uint64_t>(b, e + kAtSize), sizes[i]);
    EXPECT_EQ(get<uint64_t>(b, e + kAtChecksum), crc32c(std::span(b.data() + offsets[i], sizes[i])));
  }
  EXPECT_EQ(std::string(reinterpret_cast<const char*>(b.data() + kTable)), "pca-mean");
  EXPECT_EQ(get<uint64_t>(b, kTable + kAtRows), 2u);
  EXPECT_EQ(get<uint64_t>(b, kTable + kAtColumns), 3u);
  std::vector<uint8_t> zeroed(b.begin(), b.begin() + 336);
  put<uint32_t>(zeroed, kAtHeaderChecksum, 0);
  EXPECT_EQ(get<uint32_t>(b, kAtHeaderChecksum), crc32c(zeroed));
  for (size_t i : {336, 383, 408, 447, 458, 511}) EXPECT_EQ(b[i], 0) << i;
}

TEST_F(BakeFileTest, ANewWriteReplacesTheOldFileAndLeavesNoTemporaryFile) {
  const std::string path = file("a.bake");
  write_bake_file(path, test_header(), small_sections());
  EXPECT_EQ(entries(), std::vector<std::string>{"a.bake"});
  BakeFileHeader other = test_header();
  other.geometry_hash = 42;
  write_bake_file(path, other, {});
  EXPECT_EQ(entries(), std::vector<std::string>{"a.bake"});
  const BakeFile f = read_bake_file(path);
  EXPECT_EQ(f.header.geometry_hash, 42u);
  EXPECT_TRUE(f.sections.empty());
  EXPECT_EQ(fs::file_size(path), 120u);
}

// ---- expectations ---------------------------------------------------------------------------------

TEST_F(BakeFileTest, ExpectationsThatHoldAreAccepted) {
  const std::string path = file("a.bake");
  write_bake_file(path, test_header(), small_sections());
  BakeExpectation e;
  e.geometry_hash = test_header().geometry_hash;
  e.parameters = test_parameters();
  e.sections = {{"pca-mean", ElementType::F32, 2, 3},
                {"pca-coefficients", ElementType::F32, 1, std::nullopt, true},
                {"visibility", ElementType::U32, std::nullopt, std::nullopt}};
  EXPECT_EQ(read_bake_file(path, e).sections.size(), 3u);
}

TEST_F(BakeFileTest, EachMismatchHasItsKindAndSaysWhat) {
  const std::string path = file("a.bake");
  write_bake_file(path, test_header(), small_sections());
  auto check = [&](const BakeExpectation& e, BakeFileErrorKind kind, std::vector<std::string> fragments) {
    try {
      read_bake_file(path, e);
      ADD_FAILURE() << "expected " << to_string(kind);
    } catch (const BakeFileError& error) {
      EXPECT_EQ(error.kind(), kind) << error.what();
      EXPECT_EQ(error.path(), path);
      fragments.push_back(path);
      fragments.push_back("run `bake` again");
      for (const auto& f : fragments) EXPECT_NE(std::string(error.what()).find(f), std::string::npos) << f << " in: " << error.what();
    }
  };
  BakeExpectation geometry;
  geometry.geometry_hash = 0x1111;
  check(geometry, BakeFileErrorKind::GeometryMismatch, {"0xfeedfacecafebeef", "0x0000000000001111", "scene changed"});

  BakeExpectation parameters;
  parameters.parameters = test_parameters();
  parameters.parameters->pca_terms = 48;
  parameters.parameters->distance_scale = 3.5f;
  check(parameters, BakeFileErrorKind::ParameterMismatch,
        {"pca_terms is 4 in the file, 48 expected", "distance_scale is 3.25 in the file, 3.5 expected"});
  parameters.parameters = test_parameters();
  parameters.parameters->vertex_end = 13;
  check(parameters, BakeFileErrorKind::ParameterMismatch, {"vertex_end is 12 in the file, 13 expected"});

  BakeExpectation missing;
  missing.sections = {{"pca-mean", ElementType::F32, 2, 3}, {"ssdf", ElementType::F16, 4, 4}};
  check(missing, BakeFileErrorKind::SectionMismatch, {"section 'ssdf' is missing (expected f16 4 x 4)", "the file has: pca-mean"});

  BakeExpectation shape;
  shape.sections = {{"pca-mean", ElementType::F32, 3, 3}};
  check(shape, BakeFileErrorKind::SectionMismatch, {"section 'pca-mean' is f32 2 x 3, expected f32 3 x 3"});
  shape.sections = {{"pca-coefficients", ElementType::F32, 1, 5}};  // f16 in the file, not accepted
  check(shape, BakeFileErrorKind::SectionMismatch, {"is f16 1 x 5, expected f32 1 x 5"});
  shape.sections = {{"visibility", ElementType::U8, std::nullopt, 2}};
  check(shape, BakeFileErrorKind::SectionMismatch, {"is u32 1 x 2, expected u8 any x 2"});
}

// ---- damaged files --------------------------------------------------------------------------------

// The damaged copies are made in place (ftruncate, pwrite) rather than rewritten: ext4 flushes a
// file that is truncated to zero and rewritten on close, which made this test take seconds.
TEST_F(BakeFileTest, TruncationAtEveryByteIsAnError) {
  const std::vector<uint8_t> good = small_file_bytes();
  const std::string path = file("cut.bake");
  write_bytes(path, good);
  EXPECT_NO_THROW(read_bake_file(path));
  for (size_t n = good.size(); n-- > 0;) {
    ASSERT_EQ(::truncate(path.c_str(), off_t(n)), 0) << std::strerror(errno);
    try {
      read_bake_file(path);
      FAIL() << "a file cut to " << n << " bytes was accepted";
    } catch (const BakeFileError& e) {
      ASSERT_EQ(e.kind(), BakeFileErrorKind::Corrupt) << n << ": " << e.what();
      if (n > 0) {
        ASSERT_NE(std::string(e.what()).find("truncated"), std::string::npos) << e.what();
      }
    }
  }
}

// Every byte of the file is checksummed or required to be zero: no flip goes unnoticed, padding included.
TEST_F(BakeFileTest, EveryBitFlipAnywhereIsAnError) {
  const std::vector<uint8_t> good = small_file_bytes();
  const std::string path = file("flip.bake");
  write_bytes(path, good);
  const int fd = ::open(path.c_str(), O_WRONLY | O_CLOEXEC);
  ASSERT_GE(fd, 0);
  for (size_t bit = 0; bit < good.size() * 8; ++bit) {
    const size_t at = bit / 8;
    const uint8_t flipped = good[at] ^ uint8_t(1u << (bit % 8));
    ASSERT_EQ(::pwrite(fd, &flipped, 1, off_t(at)), 1);
    const BakeFileErrorKind kind = error_kind(path);
    ASSERT_EQ(::pwrite(fd, &good[at], 1, off_t(at)), 1);
    const bool in_version = at >= kAtVersion && at < kAtVersion + 4;
    ASSERT_EQ(kind, in_version ? BakeFileErrorKind::VersionMismatch : BakeFileErrorKind::Corrupt) << "bit " << bit;
  }
  ::close(fd);
  EXPECT_NO_THROW(read_bake_file(path));
}

TEST_F(BakeFileTest, AppendedBytesAreAnError) {
  std::vector<uint8_t> b = small_file_bytes();
  b.push_back(0);
  const std::string path = file("long.bake");
  write_bytes(path, b);
  const std::string message = thrown_message<BakeFileError>([&] { read_bake_file(path); });
  EXPECT_NE(message.find("1 more than its header records"), std::string::npos) << message;
}

TEST_F(BakeFileTest, DamagedDataNamesItsSection) {
  std::vector<uint8_t> b = small_file_bytes();
  b[450] ^= 0x10;  // inside pca-coefficients [448, 458)
  const std::string path = file("bad.bake");
  write_bytes(path, b);
  try {
    read_bake_file(path);
    FAIL();
  } catch (const BakeFileError& e) {
    EXPECT_EQ(e.kind(), BakeFileErrorKind::Corrupt);
    EXPECT_EQ(e.section(), "pca-coefficients");
    EXPECT_NE(std::string(e.what()).find("the data is damaged"), std::string::npos) << e.what();
  }
  b = small_file_bytes();
  b[420] = 1;  // in the gap [408, 448)
  write_bytes(path, b);
  EXPECT_NE(thrown_message<BakeFileError>([&] { read_bake_file(path); }).find("padding bytes [408, 448)"), std::string::npos);
}

// Tables that pass the header checksum (as a buggy writer could make them) but break a rule.
TEST_F(BakeFileTest, CraftedHeadersAndTablesAreRejected) {
  const std::vector<uint8_t> good = small_file_bytes();
  const std::string path = file("crafted.bake");
  struct Case {
    std::string what;
    std::function<void(std::vector<uint8_t>&)> edit;
    std::string message;
  };
  const size_t e1 = kTable + kEntry;  // the second entry, pca-coefficients
  const std::vector<Case> cases = {
      {"name without NUL", [&](auto& b) { std::memset(b.data() + e1, 'x', 24); }, "not NUL-terminated"},
      {"empty name", [&](auto& b) { std::memset(b.data() + e1, 0, 24); }, "the name is empty"},
      {"junk after NUL", [&](auto& b) { b[e1 + 22] = 'z'; }, "after the section name's NUL"},
      {"unprintable name", [&](auto& b) { b[e1] = 0x07; }, "printable ASCII"},
      {"duplicate name", [&](auto& b) { std::memcpy(b.data() + e1, b.data() + kTable, 24); }, "two sections have this name"},
      {"unknown type", [&](auto& b) { put<uint32_t>(b, e1 + kAtType, 9); }, "element type 9 is unknown"},
      {"reserved", [&](auto& b) { put<uint32_t>(b, e1 + kAtReserved, 1); }, "reserved field is 1"},
      {"size vs shape", [&](auto& b) { put<uint64_t>(b, e1 + kAtRows, 2); }, "the size is 10 bytes, expected 20"},
      {"misplaced", [&](auto& b) { put<uint64_t>(b, e1 + kAtOffset, 416); }, "starts at byte 416, expected 448"},
      {"overlap", [&](auto& b) { put<uint64_t>(b, e1 + kAtOffset, 384); }, "starts at byte 384, expected 448"},
      {"wide checksum", [&](auto& b) { put<uint64_t>(b, e1 + kAtChecksum, get<uint64_t>(b, e1 + kAtChecksum) | (1ull << 40)); },
       "upper 32 bits"},
      {"header size", [&](auto& b) { put<uint32_t>(b, kAtHeaderSize, 128); }, "header size is 128, expected 120"},
      {"section count", [&](auto& b) { put<uint32_t>(b, kAtSectionCount, 100'000); }, "100000 sections, at most 256"},
      {"fewer sections", [&](auto& b) { put<uint32_t>(b, kAtSectionCount, 2); }, "starts at byte 384, expected 320"},
      {"trailing bytes the header counts",
       [&](auto& b) {
         b.resize(b.size() + 8);
         put<uint64_t>(b, kAtFileSize, b.size());
       },
       "the sections end at byte 520, but the file has 528 bytes"},
      {"vertex range", [&](auto& b) { put<uint32_t>(b, kAtParameters + 8, 20); }, "vertex range [20, 12) of 40"},
      {"reserved parameter", [&](auto& b) { put<uint64_t>(b, kAtParameters + 64, 5); }, "reserved[1] is 0x5"},
  };
  for (const auto& c : cases) {
    std::vector<uint8_t> b = good;
    c.edit(b);
    fix_header_checksum(b);
    write_bytes(path, b);
    try {
      read_bake_file(path);
      ADD_FAILURE() << c.what << ": accepted";
    } catch (const BakeFileError& e) {
      EXPECT_EQ(e.kind(), BakeFileErrorKind::Corrupt) << c.what;
      EXPECT_NE(std::string(e.what()).find(c.message), std::string::npos) << c.what << ": " << e.what();
    }
  }
}

// A table that claims a terabyte, or sizes whose product overflows, must fail before allocating.
TEST_F(BakeFileTest, HugeClaimsFailFastWithoutAllocating) {
  const std::vector<uint8_t> good = small_file_bytes();
  const std::string path = file("huge.bake");
  const size_t e0 = kTable;
  const auto start = std::chrono::steady_clock::now();

  std::vector<uint8_t> b = good;  // 1 TiB of f32, the file's recorded size left as it is
  put<uint64_t>(b, e0 + kAtRows, 1ull << 28);
  put<uint64_t>(b, e0 + kAtColumns, 1ull << 10);
  put<uint64_t>(b, e0 + kAtSize, 1ull << 40);
  fix_header_checksum(b);
  write_bytes(path, b);
  std::string message = thrown_message<BakeFileError>([&] { read_bake_file(path); });
  EXPECT_NE(message.find("claims 1099511627776 bytes, more than the whole file's 520"), std::string::npos) << message;

  put<uint64_t>(b, kAtFileSize, (1ull << 40) + 1024);  // and a recorded file size to match
  fix_header_checksum(b);
  write_bytes(path, b);
  message = thrown_message<BakeFileError>([&] { read_bake_file(path); });
  EXPECT_NE(message.find("truncated: 520 bytes of the 1099511628800"), std::string::npos) << message;

  b = good;  // 2^33 x 2^33 elements: the element count overflows
  put<uint64_t>(b, e0 + kAtRows, 1ull << 33);
  put<uint64_t>(b, e0 + kAtColumns, 1ull << 33);
  fix_header_checksum(b);
  write_bytes(path, b);
  message = thrown_message<BakeFileError>([&] { read_bake_file(path); });
  EXPECT_NE(message.find("overflow 64 bits"), std::string::npos) << message;

  b = good;  // size and shape agree: 2^62 bytes
  put<uint64_t>(b, e0 + kAtRows, 1ull << 60);
  put<uint64_t>(b, e0 + kAtColumns, 1);
  put<uint64_t>(b, e0 + kAtSize, 1ull << 62);
  fix_header_checksum(b);
  write_bytes(path, b);
  EXPECT_EQ(error_kind(path), BakeFileErrorKind::Corrupt);
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(), 1.0);

  // And under an address-space limit, where a huge allocation would throw bad_alloc, not BakeFileError.
  b = good;
  put<uint64_t>(b, e0 + kAtRows, 1ull << 28);
  put<uint64_t>(b, e0 + kAtColumns, 1ull << 10);
  put<uint64_t>(b, e0 + kAtSize, 1ull << 40);
  put<uint64_t>(b, kAtFileSize, (1ull << 40) + 1024);
  fix_header_checksum(b);
  write_bytes(path, b);
  auto read_under_limit = [&] {
#if !defined(__SANITIZE_ADDRESS__)  // AddressSanitizer reserves terabytes of shadow memory up front
    const rlimit limit{rlim_t(4) << 30, rlim_t(4) << 30};
    if (::setrlimit(RLIMIT_AS, &limit) != 0) ::_exit(3);
#endif
    try {
      read_bake_file(path);
    } catch (const BakeFileError&) {
      ::_exit(0);
    } catch (...) {
      ::_exit(1);
    }
    ::_exit(2);
  };
  const int status = wait_status_of_child(read_under_limit);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << "wait status " << status;
}

TEST_F(BakeFileTest, OtherFormatVersionsAskForARebake) {
  const std::vector<uint8_t> good = small_file_bytes();
  const std::string path = file("other-version.bake");
  for (uint32_t version : {0u, kBakeFormatVersion - 1, kBakeFormatVersion + 1}) {
    std::vector<uint8_t> b = good;
    put<uint32_t>(b, kAtVersion, version);
    write_bytes(path, b);
    try {
      read_bake_file(path);
      FAIL();
    } catch (const BakeFileError& e) {
      EXPECT_EQ(e.kind(), BakeFileErrorKind::VersionMismatch);
      const std::string m = e.what();
      EXPECT_NE(m.find(fmt::format("format version {}, this build of sgbounce reads version {}", version, kBakeFormatVersion)), std::string::npos) << m;
      EXPECT_NE(m.find(version > kBakeFormatVersion ? "a newer build" : "an older build"), std::string::npos) << m;
      EXPECT_NE(m.find("`render` re-bakes automatically"), std::string::npos) << m;
    }
  }
  // Just the first 12 bytes of a file of the next version: the version is what is reported.
  std::vector<uint8_t> b(good.begin(), good.begin() + 12);
  put<uint32_t>(b, kAtVersion, kBakeFormatVersion + 1);
  write_bytes(path, b);
  EXPECT_EQ(error_kind(path), BakeFileErrorKind::VersionMismatch);
}

TEST_F(BakeFileTest, OtherFilesAreNotBakeFiles) {
  const std::string path = file("text.bake");
  const std::string text = "{\"this\": \"is json, not a bake file, and long enough to have a header's worth of bytes\"}";
  write_bytes(path, std::span(reinterpret_cast<const uint8_t*>(text.data()), text.size()));
  EXPECT_NE(thrown_message<BakeFileError>([&] { read_bake_file(path); }).find("not a bake file"), std::string::npos);
  write_bytes(path, {});
  EXPECT_NE(thrown_message<BakeFileError>([&] { read_bake_file(path); }).find("the file is empty"), std::string::npos);
}

TEST_F(BakeFileTest, MissingPathsFoldersAndFifosGiveClearErrors) {
  auto expect = [&](const std::string& path, BakeFileErrorKind kind, const std::string& fragment) {
    try {
      read_bake_file(path);
      ADD_FAILURE() << path << ": accepted";
    } catch (const BakeFileError& e) {
      EXPECT_EQ(e.kind(), kind) << e.what();
      EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
    }
  };
  expect(file("none.bake"), BakeFileErrorKind::Missing, "there is no such file. Run `bake` to create it");
  fs::create_directory(file("folder.bake"));
  expect(file("folder.bake"), BakeFileErrorKind::Unreadable, "it is a folder, expected a bake file");
  write_bytes(file("plain"), {});
  expect(file("plain") + "/x.bake", BakeFileErrorKind::Missing, "not a folder");
  ASSERT_EQ(::mkfifo(file("fifo.bake").c_str(), 0600), 0);
  expect(file("fifo.bake"), BakeFileErrorKind::Unreadable, "not a regular file");
  if (::geteuid() != 0) {  // root reads anything
    write_bake_file(file("locked.bake"), test_header(), {});
    fs::permissions(file("locked.bake"), fs::perms::none);
    expect(file("locked.bake"), BakeFileErrorKind::Unreadable, "Permission denied");
  }
}

// ---- writing: failures and crashes ----------------------------------------------------------------

TEST_F(BakeFileTest, WritingIntoAMissingFolderFailsAndLeavesNothing) {
  const std::string path = file("no/such/folder/a.bake");
  const std::string message = thrown_message<Error>([&] { write_bake_file(path, test_header(), small_sections()); });
  EXPECT_NE(message.find(path), std::string::npos) << message;
  EXPECT_NE(message.find("No such file or directory"), std::string::npos) << message;
  EXPECT_NE(message.find("exists and is writable"), std::string::npos) << message;
  EXPECT_TRUE(entries().empty());
}

TEST_F(BakeFileTest, WritingIntoAReadOnlyFolderFailsAndLeavesTheOldFile) {
  if (::geteuid() == 0) GTEST_SKIP() << "root writes into read-only folders";
  const std::string path = file("a.bake");
  write_bake_file(path, test_header(), small_sections());
  const auto old_bytes = read_bytes(path);
  fs::permissions(dir_, fs::perms::owner_read | fs::perms::owner_exec);
  const std::string message = thrown_message<Error>([&] { write_bake_file(path, test_header(), {}); });
  EXPECT_NE(message.find("Permission denied"), std::string::npos) << message;
  fs::permissions(dir_, fs::perms::owner_all);
  EXPECT_EQ(entries(), std::vector<std::string>{"a.bake"});
  EXPECT_EQ(read_bytes(path), old_bytes);
}

TEST_F(BakeFileTest, AFailedRenameRemovesTheTemporaryFile) {
  const std::string path = file("target.bake");
  fs::create_directory(path);  // rename(2) cannot replace a folder with a file
  fs::create_directory(path + "/keep");  // not empty either
  const std::string message = thrown_message<Error>([&] { write_bake_file(path, test_header(), small_sections()); });
  EXPECT_NE(message.find("renaming"), std::string::npos) << message;
  EXPECT_EQ(entries(), std::vector<std::string>{"target.bake"});
}

// A write error in the middle of the data (here: the file-size limit, EFBIG) removes the temporary file.
TEST_F(BakeFileTest, AWriteErrorMidFileRemovesTheTemporaryFileAndKeepsTheOldOne) {
  const std::string path = file("a.bake");
  write_bake_file(path, test_header(), small_sections());
  const auto old_bytes = read_bytes(path);
  const std::vector<float> big(1 << 16, 1.0f);
  const std::vector<BakeSection> sections = {make_float_section("big", ElementType::F32, big, 1, big.size())};

  rlimit saved{};
  ASSERT_EQ(::getrlimit(RLIMIT_FSIZE, &saved), 0);
  auto* const previous_handler = ::signal(SIGXFSZ, SIG_IGN);
  rlimit small = saved;
  small.rlim_cur = 4096;
  ASSERT_EQ(::setrlimit(RLIMIT_FSIZE, &small), 0);
  const std::string message = thrown_message<Error>([&] { write_bake_file(path, test_header(), sections); });
  ASSERT_EQ(::setrlimit(RLIMIT_FSIZE, &saved), 0);
  ::signal(SIGXFSZ, previous_handler);

  EXPECT_NE(message.find("File too large"), std::string::npos) << message;
  EXPECT_EQ(entries(), std::vector<std::string>{"a.bake"});
  EXPECT_EQ(read_bytes(path), old_bytes);
}

TEST_F(BakeFileTest, TheWriterRefusesInvalidSectionsBeforeTouchingTheDisk) {
  const std::string path = file("a.bake");
  auto refuse = [&](std::vector<BakeSection> sections, const std::string& fragment, BakeFileHeader header = test_header()) {
    const std::string message = thrown_message<Error>([&] { write_bake_file(path, header, sections); });
    EXPECT_NE(message.find(fragment), std::string::npos) << message;
    EXPECT_TRUE(entries().empty());
  };
  const std::vector<float> four = {1, 2, 3, 4};
  auto section = [&](std::string name) { return make_float_section(std::move(name), ElementType::F32, four, 2, 2); };
  refuse({section("")}, "the name is empty");
  refuse({section(std::string(24, 'a'))}, "24 characters, at most 23");
  refuse({section("with space")}, "byte 0x20");
  refuse({section("twice"), section("twice")}, "two sections are named 'twice'");
  BakeSection wrong = section("wrong");
  wrong.rows = 3;
  refuse({wrong}, "16 bytes for f32 3 x 2 (expected 24)");
  BakeFileHeader header = test_header();
  header.parameters.vertex_end = 41;
  refuse({}, "vertex range [10, 41) of 40", header);
  header = test_header();
  header.parameters.reserved[2] = 1;
  refuse({}, "reserved[2]", header);
  EXPECT_THROW(make_float_section("n", ElementType::F32, four, 3, 1), Error);
  EXPECT_THROW(make_float_section("n", ElementType::U32, four, 2, 2), Error);
}

// Kills the writing process at each stage (SIGKILL: no destructor, no cleanup) and checks what is
// left: the old file or none under the final name, never a partial one.
TEST_F(BakeFileTest, AWriterKilledAtAnyStageLeavesTheOldFileOrNone) {
  const std::string path = file("a.bake");
  using detail::WriteStage;
  struct KillPoint {
    WriteStage stage;
    int occurrence;  // for SectionWritten: after which section
  };
  const KillPoint points[] = {{WriteStage::TempOpened, 1},     {WriteStage::TableWritten, 1},
                              {WriteStage::SectionWritten, 1}, {WriteStage::SectionWritten, 2},
                              {WriteStage::SectionWritten, 3}, {WriteStage::Flushed, 1}};
  BakeFileHeader new_header = test_header();
  new_header.geometry_hash = 7;
  for (bool with_old_file : {false, true}) {
    for (const KillPoint& point : points) {
      fs::remove_all(dir_);
      fs::create_directories(dir_);
      std::vector<uint8_t> old_bytes;
      if (with_old_file) {
        write_bake_file(path, test_header(), {});
        old_bytes = read_bytes(path);
      }
      auto write_and_die = [&] {
        int seen = 0;
        detail::write_bake_file(path, new_header, small_sections(), [&](WriteStage stage, uint64_t) {
          if (stage == point.stage && ++seen == point.occurrence) ::raise(SIGKILL);
        });
      };
      const int status = wait_status_of_child(write_and_die);
      ASSERT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL) << "wait status " << status;
      const std::string where = fmt::format("stage {}, occurrence {}, old file {}", int(point.stage), point.occurrence, with_old_file);
      const auto names = entries();
      ASSERT_EQ(names.size(), with_old_file ? 2u : 1u) << where;
      if (with_old_file) {
        EXPECT_EQ(read_bytes(path), old_bytes) << where;
        EXPECT_EQ(read_bake_file(path).header.geometry_hash, test_header().geometry_hash) << where;
      } else {
        EXPECT_FALSE(fs::exists(path)) << where;
      }
      // The leftover is the temporary file; until all its data is written it is never a valid bake file.
      const std::string& temp = names[0] == "a.bake" ? names[1] : names[0];
      EXPECT_EQ(temp.rfind(fmt::format("a.bake.tmp-"), 0), 0u) << temp;
      const bool complete = point.stage == WriteStage::Flushed || (point.stage == WriteStage::SectionWritten && point.occurrence == 3);
      if (!complete) {
        EXPECT_EQ(error_kind(dir_ / temp), BakeFileErrorKind::Corrupt) << where;
      } else {
        EXPECT_EQ(read_bake_file((dir_ / temp).string()).header.geometry_hash, 7u) << where;
      }
    }
  }
}

}  // namespace
}  // namespace sgb::bake
