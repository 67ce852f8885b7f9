// glTF 2.0 loading: tinygltf 2.7.0 parses, this file validates everything before it is used.
//
// tinygltf accepts garbage (PLATFORM.md): accessors and bufferViews out of range, index values past
// the vertex count, NaN positions; it follows `../` in URIs, and it crashes on a folder given as an
// image URI (bad_alloc) and on deeply nested JSON (its extras conversion recurses). So the loader
//   1. checks the file's size on disk, then the .glb container and the JSON nesting depth itself,
//      before tinygltf sees a byte;
//   2. gives tinygltf file callbacks that open only regular files inside the asset's folder, under
//      the size cap, and an image callback that decodes nothing (textures are not used);
//   3. validates every buffer, bufferView, accessor, mesh, node, scene, material, camera and
//      animation index and range with checked 64-bit arithmetic (accessor min/max are never trusted);
//   4. walks the node hierarchy without recursion (depth cap, cycles, shared children) and adds up
//      vertices and triangles against the caps before allocating anything;
//   5. flattens every primitive instance into world space, checking each float it reads;
//   6. reads the camera's animation (the first animation that moves the camera node or one of its
//      ancestors), checking its samplers' types, counts, times and values.
// Errors are InputErrors "<file>: <object>: <what was wrong>, <what was expected>".
#include <fmt/format.h>
#include <fmt/ranges.h>
#include <tiny_gltf.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <glm/gtc/matrix_transform.hpp>
#include <glm/gtc/quaternion.hpp>
#include <glm/gtc/type_ptr.hpp>
#include <limits>
#include <numbers>
#include <optional>
#include <set>
#include <string_view>

#include "core/error.h"
#include "core/log.h"
#include "scene/scene.h"

namespace sgb {
namespace {

namespace fs = std::filesystem;

static_assert(std::endian::native == std::endian::little, "glTF buffers are little-endian; add byte swapping");

// tinygltf takes every length as `unsigned int`: nothing of 4 GiB or more can be handed to it.
constexpr uint64_t kTinygltfMaxBytes = std::numeric_limits<uint32_t>::max();
constexpr uint32_t kGlbMagic = 0x46546C67;      // "glTF"
constexpr uint32_t kGlbChunkJson = 0x4E4F534A;  // "JSON"
constexpr uint32_t kGlbChunkBin = 0x004E4942;   // "BIN\0"

// ---------------------------------------------------------------------------------------------
// Small helpers

// Checked 64-bit arithmetic: false when the exact result does not fit.
bool checked_add(uint64_t a, uint64_t b, uint64_t& out) { return !__builtin_add_overflow(a, b, &out); }
bool checked_mul(uint64_t a, uint64_t b, uint64_t& out) { return !__builtin_mul_overflow(a, b, &out); }

// Names come from the file: keep messages one readable line however hostile the name.
std::string printable(const std::string& s) {
  constexpr size_t kMax = 64;
  std::string out;
  for (size_t i = 0; i < s.size() && i < kMax; ++i) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    out += (c < 0x20 || c == 0x7F) ? '?' : char(c);
  }
  if (s.size() > kMax) out += "...";
  return out;
}

// "mesh 'floor' (0)" or "mesh 0" when unnamed.
std::string label(std::string_view kind, const std::string& name, size_t index) {
  if (name.empty()) return fmt::format("{} {}", kind, index);
  return fmt::format("{} '{}' ({})", kind, printable(name), index);
}

std::string count_of(size_t n, std::string_view singular, std::string_view plural) {
  return fmt::format("{} {}", n, n == 1 ? singular : plural);
}

const char* component_type_name(int type) {
  switch (type) {
    case TINYGLTF_COMPONENT_TYPE_BYTE: return "BYTE";
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return "UNSIGNED_BYTE";
    case TINYGLTF_COMPONENT_TYPE_SHORT: return "SHORT";
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: return "UNSIGNED_SHORT";
    case TINYGLTF_COMPONENT_TYPE_INT: return "INT (not a glTF 2.0 type)";
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: return "UNSIGNED_INT";
    case TINYGLTF_COMPONENT_TYPE_FLOAT: return "FLOAT";
    case TINYGLTF_COMPONENT_TYPE_DOUBLE: return "DOUBLE (not a glTF 2.0 type)";
    default: return "unknown";
  }
}

// Bytes per component; 0 for a value that is no component type at all.
uint64_t component_size(int type) {
  switch (type) {
    case TINYGLTF_COMPONENT_TYPE_BYTE:
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return 1;
    case TINYGLTF_COMPONENT_TYPE_SHORT:
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: return 2;
    case TINYGLTF_COMPONENT_TYPE_INT:
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT:
    case TINYGLTF_COMPONENT_TYPE_FLOAT: return 4;
    case TINYGLTF_COMPONENT_TYPE_DOUBLE: return 8;
    default: return 0;
  }
}

const char* type_name(int type) {
  switch (type) {
    case TINYGLTF_TYPE_SCALAR: return "SCALAR";
    case TINYGLTF_TYPE_VEC2: return "VEC2";
    case TINYGLTF_TYPE_VEC3: return "VEC3";
    case TINYGLTF_TYPE_VEC4: return "VEC4";
    case TINYGLTF_TYPE_MAT2: return "MAT2";
    case TINYGLTF_TYPE_MAT3: return "MAT3";
    case TINYGLTF_TYPE_MAT4: return "MAT4";
    default: return "unknown";
  }
}

// Element size in bytes, with the column padding the spec requires for 1- and 2-byte matrices
// (each matrix column starts on a 4-byte boundary); 0 for an unknown type.
uint64_t element_size(int type, int component_type) {
  const uint64_t c = component_size(component_type);
  const auto padded_columns = [c](uint64_t rows) { return rows * ((rows * c + 3) / 4 * 4); };
  switch (type) {
    case TINYGLTF_TYPE_SCALAR: return c;
    case TINYGLTF_TYPE_VEC2: return 2 * c;
    case TINYGLTF_TYPE_VEC3: return 3 * c;
    case TINYGLTF_TYPE_VEC4: return 4 * c;
    case TINYGLTF_TYPE_MAT2: return padded_columns(2);
    case TINYGLTF_TYPE_MAT3: return padded_columns(3);
    case TINYGLTF_TYPE_MAT4: return padded_columns(4);
    default: return 0;
  }
}

const char* mode_name(int mode) {
  switch (mode) {
    case TINYGLTF_MODE_POINTS: return "POINTS";
    case TINYGLTF_MODE_LINE: return "LINES";
    case TINYGLTF_MODE_LINE_LOOP: return "LINE_LOOP";
    case TINYGLTF_MODE_LINE_STRIP: return "LINE_STRIP";
    case TINYGLTF_MODE_TRIANGLES: return "TRIANGLES";
    case TINYGLTF_MODE_TRIANGLE_STRIP: return "TRIANGLE_STRIP";
    case TINYGLTF_MODE_TRIANGLE_FAN: return "TRIANGLE_FAN";
    default: return "unknown";
  }
}

std::string list_numbers(const std::vector<double>& v) { return fmt::format("[{}]", fmt::join(v, ", ")); }

bool all_finite(const std::vector<double>& v) {
  return std::all_of(v.begin(), v.end(), [](double x) { return std::isfinite(x); });
}

bool all_finite(const glm::dmat4& m) {
  for (int c = 0; c < 4; ++c)
    for (int r = 0; r < 4; ++r)
      if (!std::isfinite(m[c][r])) return false;
  return true;
}

uint32_t load_u32_le(const unsigned char* p) {
  uint32_t v;
  std::memcpy(&v, p, 4);
  return v;
}

std::string chunk_type_name(uint32_t type) {
  if (type == kGlbChunkJson) return "JSON";
  if (type == kGlbChunkBin) return "BIN";
  return fmt::format("0x{:08X}", type);
}

// The 4 bytes at the start of a file, for "found ..." in messages.
std::string describe_magic(const std::vector<unsigned char>& data) {
  std::string text, hex;
  for (size_t i = 0; i < 4 && i < data.size(); ++i) {
    const unsigned char c = data[i];
    text += (c >= 0x20 && c < 0x7F) ? char(c) : '?';
    hex += fmt::format("{}{:02x}", i ? " " : "", c);
  }
  return fmt::format("'{}' ({})", text, hex);
}

// ---------------------------------------------------------------------------------------------
// External files: tinygltf opens buffers and images through these callbacks, never by itself.

struct Sandbox {
  std::string prefix;   // the base_dir given to tinygltf plus '/': how its joined paths start
  fs::path folder;      // the asset's folder, canonical
  uint64_t max_file_bytes = 0;
  std::vector<std::string> refusals;  // hard errors: a URI that tried to leave the folder, a folder...
  std::vector<std::string> missing;   // files that do not exist (an error only when a buffer needs it)
};

bool is_inside(const fs::path& inner, const fs::path& folder) {
  auto [f, i] = std::mismatch(folder.begin(), folder.end(), inner.begin(), inner.end());
  return f == folder.end() && i != inner.end();
}

// tinygltf joins each URI (already percent-decoded) with the base dir, then with "." (the working
// directory). Only the first is ever allowed; the URI is recovered from it and judged.
std::optional<fs::path> resolve_in_sandbox(Sandbox& box, const std::string& joined) {
  if (joined.compare(0, box.prefix.size(), box.prefix) != 0) return std::nullopt;
  const std::string uri = joined.substr(box.prefix.size());
  const std::string shown = printable(uri);
  const auto refuse = [&](std::string why) {
    box.refusals.push_back(fmt::format("external file '{}' {}", shown, why));
    return std::nullopt;
  };
  if (uri.empty()) return refuse("is an empty URI, expected a file name");
  if (uri.rfind("data:", 0) == 0) {
    // A data: URI tinygltf does not decode (only octet-stream, gltf-buffer, png, jpeg, bmp, gif
    // and text/plain base64) arrives here as if it were a file name.
    box.missing.push_back(fmt::format("data URI '{}' has a media type or encoding tinygltf cannot decode "
                                      "(expected data:application/octet-stream;base64,...)",
                                      printable(uri.substr(0, 40))));
    return std::nullopt;
  }
  if (uri.find('\0') != std::string::npos) return refuse("contains a NUL byte");
  if (uri[0] == '/') return refuse("is an absolute path; URIs must be relative to the asset's folder");
  if (uri.find('\\') != std::string::npos) return refuse("contains a backslash; URIs separate folders with '/'");
  const size_t colon = uri.find(':');
  if (colon != std::string::npos && colon < uri.find('/'))
    return refuse("has a URI scheme; only relative paths and base64 data: URIs are supported");
  const fs::path relative(uri);
  for (const fs::path& part : relative) {
    if (part == "..") return refuse("leaves the asset's folder: '..' is not allowed (keep buffers and images in or below the folder of the .gltf)");
  }
  const fs::path full = box.folder / relative;
  std::error_code ec;
  if (!fs::exists(fs::status(full, ec))) {
    box.missing.push_back(fmt::format("external file '{}' does not exist in the asset's folder '{}'", shown, box.folder.string()));
    return std::nullopt;
  }
  const fs::path real = fs::canonical(full, ec);
  if (ec) return refuse(fmt::format("cannot be resolved: {}", ec.message()));
  if (!is_inside(real, box.folder))
    return refuse(fmt::format("resolves to '{}', outside the asset's folder '{}' (a symbolic link?)", real.string(), box.folder.string()));
  const fs::file_status status = fs::status(real, ec);
  if (fs::is_directory(status)) return refuse("is a folder, expected a file");
  if (!fs::is_regular_file(status)) return refuse("is not a regular file");
  return real;
}

bool sandbox_file_exists(const std::string& path, void* user) {
  return resolve_in_sandbox(*static_cast<Sandbox*>(user), path).has_value();
}

// No expansion at all (no `~`, no environment variables): the path is what the file says.
std::string sandbox_expand_file_path(const std::string& path, void*) { return path; }

bool sandbox_read_whole_file(std::vector<unsigned char>* out, std::string* err, const std::string& path, void* user) {
  Sandbox& box = *static_cast<Sandbox*>(user);
  const std::optional<fs::path> real = resolve_in_sandbox(box, path);
  if (!real) {
    if (err) *err += "refused by the loader's file sandbox";
    return false;
  }
  std::error_code ec;
  const uint64_t size = fs::file_size(*real, ec);
  if (ec) {
    if (err) *err += ec.message();
    return false;
  }
  if (size > box.max_file_bytes) {
    box.refusals.push_back(fmt::format("external file '{}' is {} bytes, over the limit of {} bytes (GltfLimits::max_file_bytes)",
                                       printable(path.substr(box.prefix.size())), size, box.max_file_bytes));
    if (err) *err += "over the size limit";
    return false;
  }
  std::ifstream in(*real, std::ios::binary);
  out->resize(size);
  if (size > 0) in.read(reinterpret_cast<char*>(out->data()), std::streamsize(size));
  if (!in || uint64_t(in.gcount()) != size) {
    box.refusals.push_back(fmt::format("external file '{}' could not be read completely", printable(path.substr(box.prefix.size()))));
    if (err) *err += "read failed";
    return false;
  }
  return true;
}

bool sandbox_write_whole_file(std::string* err, const std::string&, const std::vector<unsigned char>&, void*) {
  if (err) *err += "the scene loader never writes files";
  return false;
}

// Textures are not used: images are never decoded (a decoder is attack surface and memory).
bool skip_image(tinygltf::Image*, const int, std::string*, std::string*, int, int, const unsigned char*, int, void*) {
  return true;
}

// ---------------------------------------------------------------------------------------------
// The loader

// An accessor whose every element lies inside its buffer (checked before this is made).
struct AccessorView {
  const unsigned char* first = nullptr;
  uint64_t stride = 0;
  uint64_t count = 0;
  int component_type = 0;
};

struct NodeInstance {
  int node = -1;
  glm::dmat4 world{1.0};
  int parent = -1;  // the parent's index in the instances, -1 for a root: the camera's chain follows it
};

// One primitive of one node instance, validated and counted before anything is allocated.
struct PrimitivePlan {
  size_t instance = 0;
  int mesh = -1;
  int primitive = -1;
  AccessorView positions;
  std::optional<AccessorView> normals;
  std::optional<AccessorView> indices;
  uint64_t triangle_count = 0;
};

class GltfLoader {
 public:
  GltfLoader(const std::string& path, const GltfLimits& limits) : path_(path), limits_(limits) {}

  Scene load() {
    const std::vector<unsigned char> bytes = read_input();
    parse(bytes);
    check_asset();
    validate_buffer_views();
    validate_accessors();
    validate_meshes();
    validate_nodes();
    validate_scenes();
    validate_animations();
    std::vector<NodeInstance> instances = walk_hierarchy();
    std::vector<PrimitivePlan> plans = plan_primitives(instances);

    Scene scene;
    scene.source = path_;
    convert_materials(scene);
    flatten(scene, instances, plans);
    if (const std::optional<size_t> camera = choose_camera(scene, instances)) animate_camera(scene, instances, *camera);
    finish(scene);
    for (const std::string& w : warnings_) log_warning(fmt::format("{}: {}", path_, w));
    return scene;
  }

 private:
  [[noreturn]] void fail(const std::string& what) const { throw InputError(fmt::format("{}: {}", path_, what)); }

  void warn_once(const std::string& what) {
    if (warned_.insert(what).second) warnings_.push_back(what);
  }

  // --- 1. the file itself ---------------------------------------------------------------------

  std::vector<unsigned char> read_input() {
    std::error_code ec;
    const fs::file_status status = fs::status(path_, ec);
    if (!fs::exists(status)) fail("no such file (expected a glTF 2.0 file, .gltf or .glb)");
    if (fs::is_directory(status)) fail("is a folder, expected a glTF 2.0 file (.gltf or .glb)");
    if (!fs::is_regular_file(status)) fail("is not a regular file, expected a glTF 2.0 file (.gltf or .glb)");
    const uint64_t size = fs::file_size(path_, ec);
    if (ec) fail(fmt::format("cannot read its size: {}", ec.message()));
    if (size > limits_.max_file_bytes)
      fail(fmt::format("the file is {} bytes, over the limit of {} bytes (GltfLimits::max_file_bytes)", size, limits_.max_file_bytes));
    if (size > kTinygltfMaxBytes) fail(fmt::format("the file is {} bytes; tinygltf reads files under 4 GiB only", size));
    if (size == 0) fail("the file is empty (0 bytes), expected glTF JSON or a binary .glb");
    std::ifstream in(path_, std::ios::binary);
    if (!in) fail("cannot be opened for reading");
    std::vector<unsigned char> bytes(size);
    in.read(reinterpret_cast<char*>(bytes.data()), std::streamsize(size));
    if (uint64_t(in.gcount()) != size) fail(fmt::format("read {} of its {} bytes (did it change while loading?)", in.gcount(), size));
    return bytes;
  }

  // The .glb container, checked completely here: tinygltf 2.7.0 checks the BIN chunk's length
  // without its 8-byte header, so a chunk that claims up to 8 bytes past the end would be read out
  // of bounds. Returns the JSON chunk's [offset, offset + size).
  std::pair<size_t, size_t> check_glb(const std::vector<unsigned char>& bytes) const {
    const uint64_t n = bytes.size();
    if (n < 12) fail(fmt::format("truncated .glb: {} bytes, but the header alone is 12 bytes", n));
    const uint32_t version = load_u32_le(&bytes[4]);
    const uint32_t length = load_u32_le(&bytes[8]);
    if (version != 2) fail(fmt::format("binary glTF version {} is not supported (expected 2)", version));
    if (length > n) fail(fmt::format("truncated .glb: the header says {} bytes, but the file has only {}", length, n));
    if (length < n) fail(fmt::format("the .glb header says {} bytes, but the file has {} (data after the last chunk)", length, n));
    uint64_t offset = 12;
    size_t index = 0;
    std::pair<size_t, size_t> json{0, 0};
    while (offset < n) {
      if (n - offset < 8)
        fail(fmt::format("truncated .glb: chunk {} at byte {} needs an 8-byte header, only {} bytes are left", index, offset, n - offset));
      const uint32_t chunk_length = load_u32_le(&bytes[offset]);
      const uint32_t chunk_type = load_u32_le(&bytes[offset + 4]);
      const uint64_t data_start = offset + 8;
      if (chunk_length > n - data_start)
        fail(fmt::format("chunk {} ({}) at byte {} has length {}, past the end of the file ({} bytes, {} left after the chunk header)",
                         index, chunk_type_name(chunk_type), offset, chunk_length, n, n - data_start));
      if (chunk_length % 4 != 0)
        fail(fmt::format("chunk {} ({}) has length {}, not a multiple of 4 (chunks are padded to 4 bytes)", index, chunk_type_name(chunk_type), chunk_length));
      if (index == 0) {
        if (chunk_type != kGlbChunkJson) fail(fmt::format("the first chunk is {}, expected the JSON chunk", chunk_type_name(chunk_type)));
        if (chunk_length == 0) fail("the JSON chunk is empty");
        json = {size_t(data_start), size_t(chunk_length)};
      } else if (index == 1 && chunk_type != kGlbChunkBin) {
        fail(fmt::format("chunk 1 is {}, expected BIN (tinygltf 2.7.0 accepts no other chunk after the JSON)", chunk_type_name(chunk_type)));
      }
      offset = data_start + chunk_length;
      ++index;
    }
    if (index == 0) fail("the .glb has no chunks, expected a JSON chunk after the 12-byte header");
    return json;
  }

  // tinygltf converts extras and extensions with a recursive function, so deeply nested JSON
  // overflows the stack (PLATFORM.md). The nesting is measured here first, without recursion.
  void check_json(const unsigned char* text, size_t size) const {
    size_t i = 0;
    if (size >= 3 && text[0] == 0xEF && text[1] == 0xBB && text[2] == 0xBF) i = 3;  // UTF-8 byte order mark
    while (i < size && (text[i] == ' ' || text[i] == '\t' || text[i] == '\n' || text[i] == '\r')) ++i;
    if (i == size) fail("the JSON is blank, expected a glTF JSON object");
    if (text[i] != '{') {
      const unsigned char c = text[i];
      fail(fmt::format("not glTF: expected a JSON object ('{{') or the .glb magic 'glTF' at byte {}, found {}", i,
                       (c >= 0x20 && c < 0x7F) ? fmt::format("'{}'", char(c)) : fmt::format("byte 0x{:02x}", c)));
    }
    uint32_t depth = 0;
    uint64_t line = 1, line_start = 0;
    bool in_string = false;
    for (; i < size; ++i) {
      const unsigned char c = text[i];
      if (in_string) {
        if (c == '\\') {
          ++i;
        } else if (c == '"') {
          in_string = false;
        } else if (c == '\n') {
          ++line, line_start = i + 1;
        }
        continue;
      }
      if (c == '"') {
        in_string = true;
      } else if (c == '\n') {
        ++line, line_start = i + 1;
      } else if (c == '[' || c == '{') {
        if (++depth > limits_.max_json_depth)
          fail(fmt::format("JSON nesting exceeds the limit of {} levels at byte {} (line {}, column {}) (GltfLimits::max_json_depth)",
                           limits_.max_json_depth, i, line, i - line_start + 1));
      } else if ((c == ']' || c == '}') && depth > 0) {
        --depth;
      }
    }
  }

  void parse(const std::vector<unsigned char>& bytes) {
    const bool binary = bytes.size() >= 4 && load_u32_le(bytes.data()) == kGlbMagic;
    std::string extension = fs::path(path_).extension().string();
    std::transform(extension.begin(), extension.end(), extension.begin(), [](unsigned char c) { return char(std::tolower(c)); });
    if (!binary && extension == ".glb")
      fail(fmt::format("not a binary glTF file: the first 4 bytes are {}, expected the magic 'glTF'", describe_magic(bytes)));

    std::error_code ec;
    sandbox_.folder = fs::canonical(fs::absolute(fs::path(path_)).parent_path(), ec);
    if (ec) fail(fmt::format("cannot resolve the asset's folder: {}", ec.message()));
    const std::string base_dir = sandbox_.folder.string();
    sandbox_.prefix = base_dir.back() == '/' ? base_dir : base_dir + "/";  // as tinygltf's JoinPath joins
    sandbox_.max_file_bytes = limits_.max_file_bytes;

    tinygltf::TinyGLTF gltf;
    gltf.SetFsCallbacks({&sandbox_file_exists, &sandbox_expand_file_path, &sandbox_read_whole_file, &sandbox_write_whole_file, &sandbox_});
    gltf.SetImageLoader(&skip_image, nullptr);
    std::string err, warn;
    bool ok = false;
    try {
      if (binary) {
        const auto [json_offset, json_size] = check_glb(bytes);
        check_json(bytes.data() + json_offset, json_size);
        ok = gltf.LoadBinaryFromMemory(&model_, &err, &warn, bytes.data(), unsigned(bytes.size()), base_dir);
      } else {
        check_json(bytes.data(), bytes.size());
        ok = gltf.LoadASCIIFromString(&model_, &err, &warn, reinterpret_cast<const char*>(bytes.data()), unsigned(bytes.size()), base_dir);
      }
    } catch (const InputError&) {
      throw;
    } catch (const std::exception& e) {
      fail(fmt::format("tinygltf failed while parsing: {}", e.what()));
    }
    // A refusal is an error even where tinygltf carried on (it only warns about images it cannot read).
    if (!sandbox_.refusals.empty()) {
      std::string more = sandbox_.refusals.size() > 1 ? fmt::format(" (and {} more)", sandbox_.refusals.size() - 1) : "";
      fail(sandbox_.refusals.front() + more);
    }
    const auto one_line = [](std::string s) {
      while (!s.empty() && (s.back() == '\n' || s.back() == ' ')) s.pop_back();
      std::replace(s.begin(), s.end(), '\n', ';');
      return s;
    };
    if (!ok) {
      if (!sandbox_.missing.empty()) fail(fmt::format("{} (tinygltf: {})", sandbox_.missing.front(), one_line(err)));
      fail(fmt::format("tinygltf rejected it: {}", err.empty() ? "no reason given" : one_line(err)));
    }
    for (const std::string& text : {warn, err}) {
      size_t start = 0;
      while (start < text.size()) {
        size_t end = text.find('\n', start);
        if (end == std::string::npos) end = text.size();
        if (end > start) warn_once("tinygltf: " + text.substr(start, end - start));
        start = end + 1;
      }
    }
  }

  // --- 2. the objects -------------------------------------------------------------------------

  void check_asset() {
    const std::string& version = model_.asset.version;
    if (version.rfind("2.", 0) != 0) fail(fmt::format("asset.version is '{}', expected 2.x (glTF 2.0)", printable(version)));
    // Extensions that leave geometry and factors readable as plain glTF; anything else required
    // (Draco, meshopt, quantization...) would be misread, so it is refused by name.
    static const std::set<std::string> harmless = {"KHR_materials_emissive_strength", "KHR_texture_transform",
                                                   "KHR_texture_basisu", "EXT_texture_webp", "KHR_lights_punctual",
                                                   "KHR_materials_unlit", "KHR_materials_ior", "KHR_materials_specular"};
    for (const std::string& ext : model_.extensionsRequired) {
      if (!harmless.count(ext) && ext.rfind("KHR_materials_", 0) != 0)
        fail(fmt::format("requires the extension '{}', which this loader does not support", printable(ext)));
    }
  }

  // "buffer 5 is out of range (the file has 1 buffer)"
  template <class T>
  void check_index(int index, const std::vector<T>& items, const std::string& where, std::string_view field,
                   std::string_view singular, std::string_view plural, bool optional) const {
    if (optional && index == -1) return;
    if (index < 0 || size_t(index) >= items.size())
      fail(fmt::format("{}: {} {} is out of range (the file has {})", where, field, index, count_of(items.size(), singular, plural)));
  }

  void validate_buffer_views() const {
    for (size_t i = 0; i < model_.bufferViews.size(); ++i) {
      const tinygltf::BufferView& view = model_.bufferViews[i];
      const std::string where = label("bufferView", view.name, i);
      check_index(view.buffer, model_.buffers, where, "buffer", "buffer", "buffers", false);
      const uint64_t buffer_size = model_.buffers[size_t(view.buffer)].data.size();
      if (view.byteLength == 0) fail(fmt::format("{}: byteLength 0, expected at least 1", where));
      uint64_t end = 0;
      if (!checked_add(view.byteOffset, view.byteLength, end))
        fail(fmt::format("{}: byteOffset {} + byteLength {} overflows 64-bit arithmetic (expected it to fit in buffer {}, {} bytes)",
                         where, view.byteOffset, view.byteLength, view.buffer, buffer_size));
      if (end > buffer_size)
        fail(fmt::format("{}: byteOffset {} + byteLength {} = {} exceeds buffer {} length {}", where, view.byteOffset, view.byteLength, end,
                         view.buffer, buffer_size));
    }
  }

  void validate_accessors() const {
    for (size_t i = 0; i < model_.accessors.size(); ++i) {
      const tinygltf::Accessor& a = model_.accessors[i];
      const std::string where = label("accessor", a.name, i);
      check_index(a.bufferView, model_.bufferViews, where, "bufferView", "bufferView", "bufferViews", true);
      const uint64_t component = component_size(a.componentType);
      const uint64_t element = element_size(a.type, a.componentType);
      if (component == 0) fail(fmt::format("{}: componentType {} is not a glTF component type", where, a.componentType));
      if (element == 0) fail(fmt::format("{}: type {} is not a glTF accessor type", where, a.type));
      if (a.count == 0) fail(fmt::format("{}: count 0, expected at least 1", where));
      if (a.bufferView == -1) continue;  // no data (zeros, or sparse): refused where it is used
      const tinygltf::BufferView& view = model_.bufferViews[size_t(a.bufferView)];
      const uint64_t stride = view.byteStride == 0 ? element : view.byteStride;
      if (view.byteStride != 0) {
        if (stride < element)
          fail(fmt::format("{}: bufferView {} byteStride {} is smaller than the element size {} ({} of {})", where, a.bufferView, stride,
                           element, type_name(a.type), component_type_name(a.componentType)));
        if (stride > 252 || stride % component != 0)
          fail(fmt::format("{}: bufferView {} byteStride {}, expected at most 252 and a multiple of the component size {}", where,
                           a.bufferView, stride, component));
      }
      // byteOffset + stride * (count - 1) + element size <= bufferView length, without overflow.
      uint64_t span = 0, end = 0;
      if (!checked_mul(stride, a.count - 1, span) || !checked_add(span, a.byteOffset, end) || !checked_add(end, element, end))
        fail(fmt::format("{}: byteOffset {} + byteStride {} x (count {} - 1) + element size {} overflows 64-bit arithmetic "
                         "(expected it to fit in bufferView {}, {} bytes)",
                         where, a.byteOffset, stride, a.count, element, a.bufferView, view.byteLength));
      if (end > view.byteLength)
        fail(fmt::format("{}: byteOffset {} + byteStride {} x (count {} - 1) + element size {} = {} exceeds bufferView {} length {}",
                         where, a.byteOffset, stride, a.count, element, end, a.bufferView, view.byteLength));
    }
  }

  std::string primitive_label(int mesh, int primitive) const {
    return fmt::format("{} primitive {}", label("mesh", model_.meshes[size_t(mesh)].name, size_t(mesh)), primitive);
  }

  void validate_meshes() const {
    for (size_t m = 0; m < model_.meshes.size(); ++m) {
      const tinygltf::Mesh& mesh = model_.meshes[m];
      for (size_t p = 0; p < mesh.primitives.size(); ++p) {
        const tinygltf::Primitive& prim = mesh.primitives[p];
        const std::string where = primitive_label(int(m), int(p));
        for (const auto& [semantic, accessor] : prim.attributes)
          check_index(accessor, model_.accessors, where, fmt::format("attribute {}: accessor", printable(semantic)), "accessor", "accessors", false);
        check_index(prim.indices, model_.accessors, where, "indices accessor", "accessor", "accessors", true);
        check_index(prim.material, model_.materials, where, "material", "material", "materials", true);
        if (prim.mode < 0 || prim.mode > 6) fail(fmt::format("{}: mode {} is not a glTF primitive mode (expected 0-6, 4 = TRIANGLES)", where, prim.mode));
      }
    }
  }

  void validate_nodes() const {
    for (size_t i = 0; i < model_.nodes.size(); ++i) {
      const tinygltf::Node& node = model_.nodes[i];
      const std::string where = label("node", node.name, i);
      check_index(node.mesh, model_.meshes, where, "mesh", "mesh", "meshes", true);
      check_index(node.camera, model_.cameras, where, "camera", "camera", "cameras", true);
      for (int child : node.children) check_index(child, model_.nodes, where, "child node", "node", "nodes", false);
      const auto check_numbers = [&](const std::vector<double>& v, std::string_view field, size_t expected) {
        if (v.empty()) return;
        if (v.size() != expected) fail(fmt::format("{}: {} has {} numbers, expected {}", where, field, v.size(), expected));
        if (!all_finite(v)) fail(fmt::format("{}: {} {} is not finite", where, field, list_numbers(v)));
      };
      check_numbers(node.matrix, "matrix", 16);
      check_numbers(node.translation, "translation", 3);
      check_numbers(node.rotation, "rotation", 4);
      check_numbers(node.scale, "scale", 3);
      if (node.matrix.size() == 16) {
        // Column-major: elements 3, 7, 11, 15 are the bottom row, (0, 0, 0, 1) for any TRS.
        const double* m = node.matrix.data();
        if (std::abs(m[3]) > 1e-6 || std::abs(m[7]) > 1e-6 || std::abs(m[11]) > 1e-6 || std::abs(m[15] - 1.0) > 1e-6)
          fail(fmt::format("{}: matrix bottom row is ({}, {}, {}, {}), expected (0, 0, 0, 1) (a TRS transform)", where, m[3], m[7], m[11], m[15]));
      }
      if (node.rotation.size() == 4) {
        const double len = std::sqrt(node.rotation[0] * node.rotation[0] + node.rotation[1] * node.rotation[1] +
                                     node.rotation[2] * node.rotation[2] + node.rotation[3] * node.rotation[3]);
        if (!(len > 1e-12) || !std::isfinite(len))
          fail(fmt::format("{}: rotation {} has length {}, expected a unit quaternion (x, y, z, w)", where, list_numbers(node.rotation), len));
      }
    }
  }

  void validate_scenes() const {
    for (size_t s = 0; s < model_.scenes.size(); ++s) {
      const tinygltf::Scene& scene = model_.scenes[s];
      for (int node : scene.nodes) check_index(node, model_.nodes, label("scene", scene.name, s), "node", "node", "nodes", false);
    }
    if (model_.defaultScene != -1 && (model_.defaultScene < 0 || size_t(model_.defaultScene) >= model_.scenes.size()))
      fail(fmt::format("the default 'scene' {} is out of range (the file has {})", model_.defaultScene,
                       count_of(model_.scenes.size(), "scene", "scenes")));
  }

  std::string animation_label(size_t a) const { return label("animation", model_.animations[a].name, a); }

  // Indices only: what a sampler's accessors hold is checked where the camera uses it (animate_camera).
  void validate_animations() const {
    for (size_t a = 0; a < model_.animations.size(); ++a) {
      const tinygltf::Animation& animation = model_.animations[a];
      const std::string where = animation_label(a);
      for (size_t k = 0; k < animation.channels.size(); ++k) {
        const tinygltf::AnimationChannel& channel = animation.channels[k];
        const std::string what = fmt::format("{}: channel {}", where, k);
        if (channel.sampler < 0 || size_t(channel.sampler) >= animation.samplers.size())
          fail(fmt::format("{}: sampler {} is out of range (the animation has {})", what, channel.sampler,
                           count_of(animation.samplers.size(), "sampler", "samplers")));
        check_index(channel.target_node, model_.nodes, what, "target node", "node", "nodes", true);
      }
      for (size_t k = 0; k < animation.samplers.size(); ++k) {
        const tinygltf::AnimationSampler& sampler = animation.samplers[k];
        const std::string what = fmt::format("{}: sampler {}", where, k);
        check_index(sampler.input, model_.accessors, what, "input accessor", "accessor", "accessors", false);
        check_index(sampler.output, model_.accessors, what, "output accessor", "accessor", "accessors", false);
      }
    }
  }

  // --- 3. the hierarchy ------------------------------------------------------------------------

  glm::dmat4 local_transform(const tinygltf::Node& node) const {
    if (node.matrix.size() == 16) return glm::make_mat4(node.matrix.data());
    glm::dmat4 m(1.0);
    if (node.translation.size() == 3) m = glm::translate(m, glm::dvec3(node.translation[0], node.translation[1], node.translation[2]));
    if (node.rotation.size() == 4) {
      // glTF stores (x, y, z, w); exporters round, so renormalise (validated non-zero above).
      const glm::dquat q = glm::normalize(glm::dquat(node.rotation[3], node.rotation[0], node.rotation[1], node.rotation[2]));
      m = m * glm::mat4_cast(q);
    }
    if (node.scale.size() == 3) m = glm::scale(m, glm::dvec3(node.scale[0], node.scale[1], node.scale[2]));
    return m;
  }

  std::string node_label(int node) const { return label("node", model_.nodes[size_t(node)].name, size_t(node)); }

  // Depth-first, children in order, with an explicit stack: a hostile hierarchy can only hit the
  // depth cap, never the real stack. A node may be visited once (glTF nodes have at most one
  // parent), which also bounds the work by the node count.
  std::vector<NodeInstance> walk_hierarchy() const {
    std::vector<int> roots;
    std::string root_source;
    if (!model_.scenes.empty()) {
      const size_t s = model_.defaultScene >= 0 ? size_t(model_.defaultScene) : 0;
      roots = model_.scenes[s].nodes;
      root_source = label("scene", model_.scenes[s].name, s);
    } else {
      std::vector<char> is_child(model_.nodes.size(), 0);
      for (const tinygltf::Node& node : model_.nodes)
        for (int child : node.children) is_child[size_t(child)] = 1;
      for (size_t i = 0; i < model_.nodes.size(); ++i)
        if (!is_child[i]) roots.push_back(int(i));
      root_source = "the root nodes (the file has no scenes)";
    }

    constexpr int kUnvisited = -2, kRoot = -1;
    std::vector<int> parent(model_.nodes.size(), kUnvisited);
    std::vector<char> on_path(model_.nodes.size(), 0);
    struct Frame {
      int node;
      glm::dmat4 world;
      size_t next_child;
      int instance;
    };
    std::vector<Frame> path;
    std::vector<NodeInstance> instances;
    const auto parent_name = [&](int p) { return p == kRoot ? root_source : node_label(p); };

    const auto enter = [&](int node, int from, const glm::dmat4& parent_world, int parent_instance) {
      if (on_path[size_t(node)]) {
        std::string cycle;
        bool in_cycle = false;
        for (const Frame& f : path) {
          in_cycle = in_cycle || f.node == node;
          if (in_cycle) cycle += fmt::format("node {} -> ", f.node);
        }
        fail(fmt::format("{} is its own ancestor: the node hierarchy has a cycle ({}node {})", node_label(node), cycle, node));
      }
      if (parent[size_t(node)] != kUnvisited)
        fail(fmt::format("{} is reached twice, from {} and from {} (a glTF node has at most one parent)", node_label(node),
                         parent_name(parent[size_t(node)]), parent_name(from)));
      if (path.size() + 1 > limits_.max_node_depth)
        fail(fmt::format("{} is at depth {} of the node hierarchy, over the limit of {} (GltfLimits::max_node_depth)", node_label(node),
                         path.size() + 1, limits_.max_node_depth));
      const glm::dmat4 world = parent_world * local_transform(model_.nodes[size_t(node)]);
      if (!all_finite(world)) fail(fmt::format("{}: world transform is not finite (the hierarchy's transforms overflow)", node_label(node)));
      parent[size_t(node)] = from;
      on_path[size_t(node)] = 1;
      instances.push_back({node, world, parent_instance});
      path.push_back({node, world, 0, int(instances.size()) - 1});
    };

    for (int root : roots) {
      enter(root, kRoot, glm::dmat4(1.0), -1);
      while (!path.empty()) {
        Frame& top = path.back();
        const std::vector<int>& children = model_.nodes[size_t(top.node)].children;
        if (top.next_child < children.size()) {
          const int child = children[top.next_child++];
          const int from = top.node, from_instance = top.instance;
          const glm::dmat4 world = top.world;  // `top` dangles once enter() pushes
          enter(child, from, world, from_instance);
        } else {
          on_path[size_t(top.node)] = 0;
          path.pop_back();
        }
      }
    }
    return instances;
  }

  // --- 4. the plan -----------------------------------------------------------------------------

  // Refuses what the loader cannot read (sparse, no data, the wrong types) and returns the view.
  AccessorView view_for_use(int index, const std::string& where, std::string_view role) const {
    const tinygltf::Accessor& a = model_.accessors[size_t(index)];
    const std::string what = fmt::format("{}: {} accessor {}", where, role, index);
    if (a.sparse.isSparse)
      fail(fmt::format("{} is sparse; sparse accessors are not supported (expected the data stored densely in a bufferView)", what));
    if (a.bufferView == -1) fail(fmt::format("{} has no bufferView (all zeros), expected data in a bufferView", what));
    const tinygltf::BufferView& view = model_.bufferViews[size_t(a.bufferView)];
    const tinygltf::Buffer& buffer = model_.buffers[size_t(view.buffer)];
    AccessorView v;
    v.first = buffer.data.data() + view.byteOffset + a.byteOffset;  // inside: validate_*() checked both ranges
    v.stride = view.byteStride == 0 ? element_size(a.type, a.componentType) : view.byteStride;
    v.count = a.count;
    v.component_type = a.componentType;
    return v;
  }

  AccessorView float3_view(int index, const std::string& where, std::string_view semantic) const {
    const tinygltf::Accessor& a = model_.accessors[size_t(index)];
    const std::string what = fmt::format("{}: {} accessor {}", where, semantic, index);
    if (a.componentType != TINYGLTF_COMPONENT_TYPE_FLOAT)
      fail(fmt::format("{} has componentType {} ({}), expected 5126 (FLOAT)", what, a.componentType, component_type_name(a.componentType)));
    if (a.type != TINYGLTF_TYPE_VEC3) fail(fmt::format("{} has type {}, expected VEC3", what, type_name(a.type)));
    if (a.normalized) fail(fmt::format("{} is normalized, expected plain floats (normalized applies to integer components only)", what));
    return view_for_use(index, where, semantic);
  }

  AccessorView index_view(int index, const std::string& where) const {
    const tinygltf::Accessor& a = model_.accessors[size_t(index)];
    const std::string what = fmt::format("{}: indices accessor {}", where, index);
    if (a.type != TINYGLTF_TYPE_SCALAR) fail(fmt::format("{} has type {}, expected SCALAR", what, type_name(a.type)));
    if (a.componentType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE && a.componentType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT &&
        a.componentType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT)
      fail(fmt::format("{} has componentType {} ({}), expected UNSIGNED_BYTE, UNSIGNED_SHORT or UNSIGNED_INT", what, a.componentType,
                       component_type_name(a.componentType)));
    if (a.normalized) fail(fmt::format("{} is normalized, expected plain unsigned integers", what));
    return view_for_use(index, where, "indices");
  }

  std::vector<PrimitivePlan> plan_primitives(const std::vector<NodeInstance>& instances) {
    const uint64_t max_vertices = std::min<uint64_t>(limits_.max_vertices, std::numeric_limits<uint32_t>::max());
    const uint64_t max_triangles = std::min<uint64_t>(limits_.max_triangles, std::numeric_limits<uint32_t>::max());
    uint64_t total_vertices = 0, total_triangles = 0;
    std::vector<PrimitivePlan> plans;
    for (size_t k = 0; k < instances.size(); ++k) {
      const int mesh_index = model_.nodes[size_t(instances[k].node)].mesh;
      if (mesh_index < 0) continue;
      const tinygltf::Mesh& mesh = model_.meshes[size_t(mesh_index)];
      for (size_t p = 0; p < mesh.primitives.size(); ++p) {
        const tinygltf::Primitive& prim = mesh.primitives[p];
        const std::string where = primitive_label(mesh_index, int(p));
        if (prim.mode != TINYGLTF_MODE_TRIANGLES) {
          warn_once(fmt::format("{}: mode {} ({}) is not supported, only TRIANGLES; the primitive is skipped", where, prim.mode, mode_name(prim.mode)));
          continue;
        }
        const auto position = prim.attributes.find("POSITION");
        if (position == prim.attributes.end()) {
          warn_once(fmt::format("{} has no POSITION attribute; the primitive is skipped", where));
          continue;
        }
        PrimitivePlan plan;
        plan.instance = k;
        plan.mesh = mesh_index;
        plan.primitive = int(p);
        plan.positions = float3_view(position->second, where, "POSITION");
        if (const auto normal = prim.attributes.find("NORMAL"); normal != prim.attributes.end()) {
          plan.normals = float3_view(normal->second, where, "NORMAL");
          if (plan.normals->count != plan.positions.count)
            fail(fmt::format("{}: NORMAL accessor {} has {} elements, expected {} (one per POSITION)", where, normal->second,
                             plan.normals->count, plan.positions.count));
        } else {
          warn_once(fmt::format("{} has no NORMAL attribute; smooth area-weighted normals are computed", where));
        }
        uint64_t corner_count = plan.positions.count;
        if (prim.indices >= 0) {
          plan.indices = index_view(prim.indices, where);
          corner_count = plan.indices->count;
          if (corner_count % 3 != 0)
            fail(fmt::format("{}: indices accessor {} has {} elements, not a multiple of 3 (TRIANGLES takes 3 per triangle)", where,
                             prim.indices, corner_count));
        } else if (corner_count % 3 != 0) {
          fail(fmt::format("{}: POSITION accessor {} has {} elements, not a multiple of 3 (a non-indexed TRIANGLES primitive takes 3 per triangle)",
                           where, position->second, corner_count));
        }
        plan.triangle_count = corner_count / 3;
        // Instancing multiplies counts: the caps apply to the scene total, before allocation.
        if (!checked_add(total_vertices, plan.positions.count, total_vertices) || total_vertices > max_vertices)
          fail(fmt::format("{} in {} brings the scene to {} vertices after instancing, over the limit of {} (GltfLimits::max_vertices)",
                           where, node_label(instances[k].node), total_vertices, max_vertices));
        if (!checked_add(total_triangles, plan.triangle_count, total_triangles) || total_triangles > max_triangles)
          fail(fmt::format("{} in {} brings the scene to {} triangles after instancing, over the limit of {} (GltfLimits::max_triangles)",
                           where, node_label(instances[k].node), total_triangles, max_triangles));
        plans.push_back(plan);
      }
    }
    total_vertices_ = total_vertices;
    total_triangles_ = total_triangles;
    return plans;
  }

  // --- 5. materials, geometry, camera ----------------------------------------------------------

  void convert_materials(Scene& scene) {
    for (size_t i = 0; i < model_.materials.size(); ++i) {
      const tinygltf::Material& m = model_.materials[i];
      const std::string where = label("material", m.name, i);
      const tinygltf::PbrMetallicRoughness& pbr = m.pbrMetallicRoughness;
      Material out;
      out.name = m.name;
      const auto check = [&](const std::vector<double>& v, std::string_view field, size_t expected) {
        if (v.size() != expected) fail(fmt::format("{}: {} has {} numbers, expected {}", where, field, v.size(), expected));
        if (!all_finite(v)) fail(fmt::format("{}: {} {} is not finite", where, field, list_numbers(v)));
      };
      check(pbr.baseColorFactor, "baseColorFactor", 4);
      out.base_color = glm::vec3(float(pbr.baseColorFactor[0]), float(pbr.baseColorFactor[1]), float(pbr.baseColorFactor[2]));
      check({pbr.metallicFactor}, "metallicFactor", 1);
      check({pbr.roughnessFactor}, "roughnessFactor", 1);
      out.metallic = float(pbr.metallicFactor);
      out.roughness = float(pbr.roughnessFactor);
      if (!m.emissiveFactor.empty()) {
        check(m.emissiveFactor, "emissiveFactor", 3);
        out.emission = glm::vec3(float(m.emissiveFactor[0]), float(m.emissiveFactor[1]), float(m.emissiveFactor[2]));
      }
      if (const auto ext = m.extensions.find("KHR_materials_emissive_strength"); ext != m.extensions.end()) {
        if (ext->second.IsObject() && ext->second.Has("emissiveStrength")) {
          const tinygltf::Value& strength = ext->second.Get("emissiveStrength");
          const double s = strength.IsNumber() ? strength.GetNumberAsDouble() : -1.0;
          if (!strength.IsNumber() || !std::isfinite(s) || s < 0.0)
            fail(fmt::format("{}: KHR_materials_emissive_strength.emissiveStrength must be a finite number >= 0", where));
          out.emission *= float(s);
        }
      }
      if (const auto ext = m.extensions.find("KHR_materials_specular"); ext != m.extensions.end() && ext->second.IsObject()) {
        if (ext->second.Has("specularFactor")) {
          const tinygltf::Value& factor = ext->second.Get("specularFactor");
          const double f = factor.IsNumber() ? factor.GetNumberAsDouble() : -1.0;
          if (!factor.IsNumber() || !(f >= 0.0 && f <= 1.0))
            fail(fmt::format("{}: KHR_materials_specular.specularFactor must be a number in [0, 1]", where));
          out.specular = float(f);
        }
        if (ext->second.Has("specularColorFactor"))
          warn_once(fmt::format("{}: KHR_materials_specular.specularColorFactor is not supported; only specularFactor "
                                "is used",
                                where));
      }
      if (!std::isfinite(out.emission.x) || !std::isfinite(out.emission.y) || !std::isfinite(out.emission.z))
        fail(fmt::format("{}: emission overflows float", where));

      std::vector<std::string> slots;
      const auto slot = [&](int texture, std::string name) {
        if (texture >= 0) slots.push_back(fmt::format("{} (texture {})", name, texture));
      };
      slot(pbr.baseColorTexture.index, "baseColorTexture");
      slot(pbr.metallicRoughnessTexture.index, "metallicRoughnessTexture");
      slot(m.normalTexture.index, "normalTexture");
      slot(m.occlusionTexture.index, "occlusionTexture");
      slot(m.emissiveTexture.index, "emissiveTexture");
      for (const auto& [ext_name, value] : m.extensions) {  // e.g. KHR_materials_clearcoat.clearcoatTexture
        if (!value.IsObject()) continue;
        for (const std::string& key : value.Keys()) {
          const tinygltf::Value& info = value.Get(key);
          if (key.size() > 7 && key.compare(key.size() - 7, 7, "Texture") == 0 && info.IsObject() && info.Has("index"))
            slots.push_back(fmt::format("{}.{}", printable(ext_name), printable(key)));
        }
      }
      if (!slots.empty())
        warn_once(fmt::format("{} uses {}; textures are not supported yet, only the factors are used", where, fmt::join(slots, ", ")));
      scene.materials.push_back(out);
    }
  }

  uint32_t default_material(Scene& scene) {
    if (!default_material_) {
      default_material_ = uint32_t(scene.materials.size());
      Material m;
      m.name = "default";
      scene.materials.push_back(m);
    }
    return *default_material_;
  }

  static glm::vec3 load_vec3(const AccessorView& v, uint64_t i) {
    float f[3];
    std::memcpy(f, v.first + i * v.stride, sizeof f);
    return {f[0], f[1], f[2]};
  }

  static uint32_t load_index(const AccessorView& v, uint64_t i) {
    const unsigned char* p = v.first + i * v.stride;
    switch (v.component_type) {
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return *p;
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
        uint16_t x;
        std::memcpy(&x, p, 2);
        return x;
      }
      default: {
        uint32_t x;
        std::memcpy(&x, p, 4);
        return x;
      }
    }
  }

  static bool finite(const glm::vec3& v) { return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z); }

  void flatten(Scene& scene, const std::vector<NodeInstance>& instances, const std::vector<PrimitivePlan>& plans) {
    scene.positions.reserve(total_vertices_);
    scene.normals.reserve(total_vertices_);
    scene.triangles.reserve(total_triangles_);
    scene.triangle_materials.reserve(total_triangles_);
    uint64_t unit_fallbacks = 0;
    std::string first_degenerate;

    for (const PrimitivePlan& plan : plans) {
      const NodeInstance& instance = instances[plan.instance];
      const tinygltf::Node& node = model_.nodes[size_t(instance.node)];
      const tinygltf::Mesh& mesh = model_.meshes[size_t(plan.mesh)];
      const tinygltf::Primitive& prim = mesh.primitives[size_t(plan.primitive)];
      const std::string where = primitive_label(plan.mesh, plan.primitive);
      const glm::dmat4& world = instance.world;
      const glm::dmat3 linear(world);
      const double det = glm::determinant(linear);
      // Normals go through the inverse transpose. The cofactor matrix (columns: cross products of
      // the linear part's columns) equals det * inverse-transpose, so it gives the same direction
      // times sign(det) and stays defined when the transform is singular.
      const glm::dmat3 cofactor(glm::cross(linear[1], linear[2]), glm::cross(linear[2], linear[0]), glm::cross(linear[0], linear[1]));
      const double normal_sign = det < 0.0 ? -1.0 : 1.0;
      const bool flip = det < 0.0;  // a mirror turns CCW into CW: swap two corners to keep CCW in front

      MeshRange range;
      range.name = node.name.empty() ? "" : node.name + "/";
      range.name += (mesh.name.empty() ? std::to_string(plan.mesh) : mesh.name) + "/" + std::to_string(plan.primitive);
      range.first_vertex = uint32_t(scene.positions.size());
      range.vertex_count = uint32_t(plan.positions.count);
      range.first_triangle = uint32_t(scene.triangles.size());
      range.material = prim.material >= 0 ? uint32_t(prim.material) : default_material(scene);

      const int position_accessor = prim.attributes.at("POSITION");
      for (uint64_t i = 0; i < plan.positions.count; ++i) {
        const glm::vec3 p = load_vec3(plan.positions, i);
        if (!finite(p))
          fail(fmt::format("{}: POSITION accessor {} element {} is ({}, {}, {}), expected finite numbers", where, position_accessor, i, p.x, p.y, p.z));
        const glm::vec3 w(world * glm::dvec4(p, 1.0));
        if (!finite(w))
          fail(fmt::format("{}: POSITION accessor {} element {} lands at ({}, {}, {}) in world space through {}, outside float range",
                           where, position_accessor, i, w.x, w.y, w.z, node_label(instance.node)));
        scene.positions.push_back(w);
      }
      const size_t base = range.first_vertex;

      if (plan.normals) {
        const int normal_accessor = prim.attributes.at("NORMAL");
        for (uint64_t i = 0; i < plan.normals->count; ++i) {
          const glm::vec3 n = load_vec3(*plan.normals, i);
          if (!finite(n))
            fail(fmt::format("{}: NORMAL accessor {} element {} is ({}, {}, {}), expected finite numbers", where, normal_accessor, i, n.x, n.y, n.z));
          const glm::dvec3 t = normal_sign * (cofactor * glm::dvec3(n));
          const double len = glm::length(t);
          if (len > 0.0 && std::isfinite(len)) {
            scene.normals.emplace_back(t / len);
          } else {
            scene.normals.emplace_back(0.0f, 1.0f, 0.0f);
            ++unit_fallbacks;
          }
        }
      }

      uint32_t kept = 0;
      for (uint64_t t = 0; t < plan.triangle_count; ++t) {
        uint32_t c[3];
        for (int k = 0; k < 3; ++k) {
          const uint64_t corner = 3 * t + uint64_t(k);
          c[k] = plan.indices ? load_index(*plan.indices, corner) : uint32_t(corner);
          if (c[k] >= plan.positions.count)
            fail(fmt::format("{}: indices accessor {} element {} is {}, past the vertex count {} (POSITION accessor {} has {} elements)", where,
                             prim.indices, corner, c[k], plan.positions.count, position_accessor, plan.positions.count));
        }
        if (flip) std::swap(c[1], c[2]);
        bool degenerate = c[0] == c[1] || c[1] == c[2] || c[0] == c[2];
        if (!degenerate) {
          // Zero area is judged on the world-space floats the renderer will use, exactly.
          const glm::dvec3 p0(scene.positions[base + c[0]]), p1(scene.positions[base + c[1]]), p2(scene.positions[base + c[2]]);
          const glm::dvec3 n = glm::cross(p1 - p0, p2 - p0);
          degenerate = n.x == 0.0 && n.y == 0.0 && n.z == 0.0;
        }
        if (degenerate) {
          if (first_degenerate.empty()) first_degenerate = fmt::format("{} in {}, triangle {}", where, node_label(instance.node), t);
          ++scene.dropped_degenerate_triangles;
          continue;
        }
        scene.triangles.emplace_back(uint32_t(base) + c[0], uint32_t(base) + c[1], uint32_t(base) + c[2]);
        scene.triangle_materials.push_back(range.material);
        ++kept;
      }
      range.triangle_count = kept;

      if (!plan.normals) {
        // Smooth, area-weighted: each triangle adds its unnormalised cross product (twice its area
        // times its unit normal) to its corners, in world space and after the winding fix.
        std::vector<glm::dvec3> sum(plan.positions.count, glm::dvec3(0.0));
        for (uint32_t t = range.first_triangle; t < range.first_triangle + kept; ++t) {
          const glm::uvec3 tri = scene.triangles[t];
          const glm::dvec3 p0(scene.positions[tri.x]), p1(scene.positions[tri.y]), p2(scene.positions[tri.z]);
          const glm::dvec3 n = glm::cross(p1 - p0, p2 - p0);
          sum[tri.x - base] += n;
          sum[tri.y - base] += n;
          sum[tri.z - base] += n;
        }
        for (const glm::dvec3& s : sum) {
          const double len = glm::length(s);
          if (len > 0.0 && std::isfinite(len)) {
            scene.normals.emplace_back(s / len);
          } else {  // a vertex no kept triangle uses, or whose triangles cancel
            scene.normals.emplace_back(0.0f, 1.0f, 0.0f);
            ++unit_fallbacks;
          }
        }
      }
      scene.meshes.push_back(range);
    }

    if (scene.dropped_degenerate_triangles > 0)
      warn_once(fmt::format("dropped {} degenerate triangles (zero area in world space, or a repeated index); the first is in {}",
                            scene.dropped_degenerate_triangles, first_degenerate));
    if (unit_fallbacks > 0)
      warn_once(fmt::format("{} vertices have no usable normal (zero length after the transform, or no triangle around them); "
                            "they get +Y",
                            unit_fallbacks));
  }

  // Returns the index of the camera's node instance (nothing when the scene has no perspective camera).
  std::optional<size_t> choose_camera(Scene& scene, const std::vector<NodeInstance>& instances) {
    for (size_t k = 0; k < instances.size(); ++k) {
      const NodeInstance& instance = instances[k];
      const int index = model_.nodes[size_t(instance.node)].camera;
      if (index < 0) continue;
      const tinygltf::Camera& camera = model_.cameras[size_t(index)];
      const std::string where = fmt::format("{} (camera {})", node_label(instance.node), index);
      if (camera.type != "perspective") {
        warn_once(fmt::format("{} is {}, not perspective; it is ignored", where, printable(camera.type)));
        continue;
      }
      const double yfov = camera.perspective.yfov;
      if (!std::isfinite(yfov) || yfov <= 0.0 || yfov >= std::numbers::pi)
        fail(fmt::format("{}: yfov {} radians, expected a number in (0, pi)", where, yfov));
      const glm::dmat3 linear(instance.world);
      const glm::dvec3 forward = linear * glm::dvec3(0.0, 0.0, -1.0);
      const glm::dvec3 up = linear * glm::dvec3(0.0, 1.0, 0.0);
      const double forward_len = glm::length(forward), up_len = glm::length(up);
      if (!(forward_len > 0.0) || !(up_len > 0.0) || glm::length(glm::cross(forward / forward_len, up / up_len)) < 1e-6)
        fail(fmt::format("{}: the node's transform collapses the camera's -Z and +Y axes (expected a rotation, translation and scale)", where));
      Camera out;
      out.eye = glm::vec3(instance.world[3]);
      out.target = glm::vec3(glm::dvec3(instance.world[3]) + forward / forward_len);
      out.up = glm::vec3(up / up_len);
      out.yfov_deg = float(yfov * 180.0 / std::numbers::pi);
      scene.camera = out;
      return k;
    }
    return std::nullopt;
  }

  // --- 6. the camera's animation ----------------------------------------------------------------

  static bool moves_a_node(const tinygltf::AnimationChannel& channel) {
    // "weights" animates morph targets, which never move the camera; other paths are extensions'.
    return channel.target_path == "translation" || channel.target_path == "rotation" || channel.target_path == "scale";
  }

  // The first animation (file order) with a translation, rotation or scale channel on the camera's
  // node or an ancestor becomes scene.camera_animation; channels of other nodes are ignored. Only
  // the samplers it uses are read and checked: other animations do not reach the renderer.
  void animate_camera(Scene& scene, const std::vector<NodeInstance>& instances, size_t camera_instance) {
    if (model_.animations.empty()) return;
    std::vector<int> chain;  // node indices, root first
    for (int k = int(camera_instance); k >= 0; k = instances[size_t(k)].parent)
      chain.push_back(instances[size_t(k)].node);
    std::reverse(chain.begin(), chain.end());
    const auto chain_position = [&](int node) {
      return size_t(std::find(chain.begin(), chain.end(), node) - chain.begin());
    };
    const auto moves_camera = [&](const tinygltf::AnimationChannel& c) {
      return moves_a_node(c) && chain_position(c.target_node) < chain.size();
    };

    std::optional<size_t> used;
    std::vector<std::string> ignored;
    for (size_t a = 0; a < model_.animations.size(); ++a) {
      const std::vector<tinygltf::AnimationChannel>& channels = model_.animations[a].channels;
      if (!std::any_of(channels.begin(), channels.end(), moves_camera)) continue;
      if (used) ignored.push_back(animation_label(a));
      else used = a;
    }
    if (!used) return;
    const std::string camera_node = node_label(chain.back());
    if (!ignored.empty()) {
      const std::string verb = ignored.size() > 1 ? fmt::format("(and {} more) move", ignored.size() - 1) : "moves";
      warn_once(fmt::format("{} also {} {} or an ancestor; only the first, {}, is used", ignored.front(), verb,
                            camera_node, animation_label(*used)));
    }

    const tinygltf::Animation& animation = model_.animations[*used];
    const std::string where = animation_label(*used);
    CameraAnimation out;
    out.name = animation.name.empty() ? fmt::format("animation {}", *used) : animation.name;
    out.source = path_;
    out.camera_node = camera_node;
    out.yfov_deg = scene.camera->yfov_deg;
    for (int index : chain) {
      const tinygltf::Node& node = model_.nodes[size_t(index)];
      CameraAnimation::Node n;
      // validate_nodes() checked the sizes and that every number is finite.
      if (node.matrix.size() == 16) n.matrix = glm::dmat4(glm::make_mat4(node.matrix.data()));
      const auto& t = node.translation;
      const auto& r = node.rotation;
      const auto& sc = node.scale;
      if (t.size() == 3) n.translation = glm::vec3(float(t[0]), float(t[1]), float(t[2]));
      if (r.size() == 4) n.rotation = glm::vec4(float(r[0]), float(r[1]), float(r[2]), float(r[3]));
      if (sc.size() == 3) n.scale = glm::vec3(float(sc[0]), float(sc[1]), float(sc[2]));
      out.chain.push_back(n);
    }

    std::set<std::pair<int, std::string>> targets;
    bool first = true;
    for (size_t k = 0; k < animation.channels.size(); ++k) {
      const tinygltf::AnimationChannel& channel = animation.channels[k];
      if (!moves_camera(channel)) continue;
      const std::string what = fmt::format("{}: channel {}", where, k);
      const std::string target = node_label(channel.target_node);
      if (!targets.insert({channel.target_node, channel.target_path}).second)
        fail(fmt::format("{} animates the {} of {} again (glTF allows one channel per node and path in an animation)",
                         what, channel.target_path, target));
      if (model_.nodes[size_t(channel.target_node)].matrix.size() == 16)
        fail(fmt::format("{} animates the {} of {}, which is given by a matrix; glTF allows animating only nodes "
                         "given by translation, rotation and scale",
                         what, channel.target_path, target));
      CameraAnimation::Channel c = read_channel(animation, channel, what);
      out.start_s = first ? c.times.front() : std::min(out.start_s, double(c.times.front()));
      out.end_s = first ? c.times.back() : std::max(out.end_s, double(c.times.back()));
      first = false;
      out.chain[chain_position(channel.target_node)].channels.push_back(std::move(c));
    }
    scene.camera_animation = std::move(out);
  }

  // One channel's sampler, read and checked against glTF 2.0, 3.11: input FLOAT SCALAR times, finite
  // and strictly increasing; output VEC3 FLOAT (translation, scale) or VEC4 FLOAT or normalized
  // integers (rotation), one element per time (three for CUBICSPLINE).
  CameraAnimation::Channel read_channel(const tinygltf::Animation& animation, const tinygltf::AnimationChannel& channel,
                                        const std::string& channel_where) const {
    using Channel = CameraAnimation::Channel;
    const tinygltf::AnimationSampler& sampler = animation.samplers[size_t(channel.sampler)];
    const std::string where = fmt::format("{} sampler {}", channel_where, channel.sampler);
    Channel out;
    out.path = channel.target_path == "translation" ? Channel::Path::Translation
               : channel.target_path == "rotation"  ? Channel::Path::Rotation
                                                    : Channel::Path::Scale;
    const bool rotation = out.path == Channel::Path::Rotation;
    const std::string& interpolation = sampler.interpolation;
    if (interpolation == "LINEAR" || interpolation.empty()) out.interpolation = Channel::Interpolation::Linear;
    else if (interpolation == "STEP") out.interpolation = Channel::Interpolation::Step;
    else if (interpolation == "CUBICSPLINE") out.interpolation = Channel::Interpolation::CubicSpline;
    else fail(fmt::format("{}: interpolation '{}', expected LINEAR, STEP or CUBICSPLINE", where,
                          printable(interpolation)));
    const bool cubic = out.interpolation == Channel::Interpolation::CubicSpline;

    const tinygltf::Accessor& input = model_.accessors[size_t(sampler.input)];
    const std::string input_what = fmt::format("{}: input accessor {}", where, sampler.input);
    if (input.componentType != TINYGLTF_COMPONENT_TYPE_FLOAT || input.normalized)
      fail(fmt::format("{} has componentType {} ({}){}, expected 5126 (FLOAT): key times in seconds", input_what,
                       input.componentType, component_type_name(input.componentType),
                       input.normalized ? ", normalized" : ""));
    if (input.type != TINYGLTF_TYPE_SCALAR)
      fail(fmt::format("{} has type {}, expected SCALAR (key times in seconds)", input_what, type_name(input.type)));
    const AccessorView times = view_for_use(sampler.input, where, "input");
    out.times.resize(times.count);
    for (uint64_t i = 0; i < times.count; ++i) {
      std::memcpy(&out.times[i], times.first + i * times.stride, sizeof(float));
      if (!std::isfinite(out.times[i]))
        fail(fmt::format("{} element {} is {}, expected a finite time in seconds", input_what, i, out.times[i]));
      if (i > 0 && !(out.times[i] > out.times[i - 1]))
        fail(fmt::format("{} element {} is {} s, not after element {} ({} s): key times must be strictly increasing",
                         input_what, i, out.times[i], i - 1, out.times[i - 1]));
    }

    const tinygltf::Accessor& output = model_.accessors[size_t(sampler.output)];
    const std::string role = fmt::format("{} output", channel.target_path);
    const std::string output_what = fmt::format("{}: {} accessor {}", where, role, sampler.output);
    const int component = output.componentType;
    AccessorView values;
    if (rotation) {
      const bool integer = component == TINYGLTF_COMPONENT_TYPE_BYTE || component == TINYGLTF_COMPONENT_TYPE_SHORT ||
                           component == TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE ||
                           component == TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT;
      if (!(component == TINYGLTF_COMPONENT_TYPE_FLOAT && !output.normalized) && !(integer && output.normalized))
        fail(fmt::format("{} has componentType {} ({}){}, expected FLOAT, or normalized BYTE, UNSIGNED_BYTE, SHORT or "
                         "UNSIGNED_SHORT (a rotation)",
                         output_what, component, component_type_name(component),
                         output.normalized ? ", normalized" : ""));
      if (output.type != TINYGLTF_TYPE_VEC4)
        fail(fmt::format("{} has type {}, expected VEC4 (a rotation quaternion x, y, z, w)", output_what,
                         type_name(output.type)));
      values = view_for_use(sampler.output, where, role);
    } else {
      values = float3_view(sampler.output, where, role);
    }
    uint64_t expected = 0;
    if (!checked_mul(times.count, cubic ? 3 : 1, expected) || values.count != expected)
      fail(fmt::format("{} has {} elements, expected {} ({} per key time of input accessor {}, which has {})",
                       output_what, values.count, expected, cubic ? "in-tangent, value and out-tangent" : "one",
                       sampler.input, times.count));

    // Normalized integers decode as glTF 2.0, 3.11 says: signed ones as max(c / max, -1).
    const auto component_at = [&](const unsigned char* p, int i) -> float {
      switch (component) {
        case TINYGLTF_COMPONENT_TYPE_BYTE: {
          int8_t c;
          std::memcpy(&c, p + i, 1);
          return std::max(float(c) / 127.0f, -1.0f);
        }
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return float(p[i]) / 255.0f;
        case TINYGLTF_COMPONENT_TYPE_SHORT: {
          int16_t c;
          std::memcpy(&c, p + 2 * i, 2);
          return std::max(float(c) / 32767.0f, -1.0f);
        }
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
          uint16_t c;
          std::memcpy(&c, p + 2 * i, 2);
          return float(c) / 65535.0f;
        }
        default: {
          float c;
          std::memcpy(&c, p + 4 * i, 4);
          return c;
        }
      }
    };
    const int width = rotation ? 4 : 3;
    out.values.resize(values.count, glm::vec4(0.0f));
    for (uint64_t i = 0; i < values.count; ++i) {
      glm::vec4& v = out.values[i];
      for (int c = 0; c < width; ++c) v[c] = component_at(values.first + i * values.stride, c);
      if (!std::isfinite(v.x) || !std::isfinite(v.y) || !std::isfinite(v.z) || !std::isfinite(v.w))
        fail(fmt::format("{} element {} is ({}, {}, {}{}), expected finite numbers", output_what, i, v.x, v.y, v.z,
                         rotation ? fmt::format(", {}", v.w) : std::string()));
      // Tangents may be zero; a key's rotation must be a usable quaternion.
      if (rotation && (!cubic || i % 3 == 1) && glm::length(glm::dvec4(v)) < 1e-12)
        fail(fmt::format("{} element {} is the quaternion ({}, {}, {}, {}), expected a unit quaternion (x, y, z, w)",
                         output_what, i, v.x, v.y, v.z, v.w));
    }
    return out;
  }

  void finish(Scene& scene) const {
    if (scene.triangles.empty())
      fail(fmt::format("the scene has no triangles to render ({} degenerate dropped; expected at least one mesh primitive with mode "
                       "TRIANGLES and non-degenerate triangles, reached from the default scene)",
                       scene.dropped_degenerate_triangles));
    scene.bounds_min = scene.bounds_max = scene.positions.front();
    for (const glm::vec3& p : scene.positions) {
      scene.bounds_min = glm::min(scene.bounds_min, p);
      scene.bounds_max = glm::max(scene.bounds_max, p);
    }
  }

  std::string path_;
  GltfLimits limits_;
  tinygltf::Model model_;
  Sandbox sandbox_;
  uint64_t total_vertices_ = 0, total_triangles_ = 0;
  std::optional<uint32_t> default_material_;
  std::vector<std::string> warnings_;
  std::set<std::string> warned_;
};

}  // namespace

Scene load_gltf(const std::string& path, const GltfLimits& limits) { return GltfLoader(path, limits).load(); }

}  // namespace sgb
