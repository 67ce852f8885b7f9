// The malformed-glTF corpus (tests/data/gltf_corpus, written by its make_corpus.py): every file must
// fail with an sgb::InputError whose message names the file and contains the text expected.json
// gives for it. One test per file, so a failure names the file; a last test makes sure no file in the
// folder is left out of expected.json. Built twice: into gltf_test, and under ASan/UBSan into
// gltf_corpus_asan, which only needs the loader and the log.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/error.h"
#include "core/log.h"
#include "scene/scene.h"

namespace sgb {
namespace {

namespace fs = std::filesystem;

fs::path corpus_dir() { return fs::path(SGB_TEST_DATA_DIR) / "data" / "gltf_corpus"; }

struct CorpusCase {
  std::string file;
  std::string expected;
  GltfLimits limits;
};

// Parsed at registration time (the cases are test parameters). A broken expected.json yields no
// cases, and CorpusIndex.ListsEveryFile then fails and says why.
std::vector<CorpusCase> corpus_cases() {
  std::vector<CorpusCase> cases;
  std::ifstream in(corpus_dir() / "expected.json");
  const nlohmann::json index = nlohmann::json::parse(in, nullptr, /*allow_exceptions=*/false);
  if (!index.is_object()) return cases;
  for (auto it = index.begin(); it != index.end(); ++it) {
    CorpusCase c;
    c.file = it.key();
    if (it->is_string()) {
      c.expected = it->get<std::string>();
    } else if (it->is_object() && it->contains("error") && (*it)["error"].is_string()) {
      c.expected = (*it)["error"].get<std::string>();
      const nlohmann::json limits = it->value("limits", nlohmann::json::object());
      for (const auto& [key, value] : limits.items()) {
        if (!value.is_number_unsigned()) continue;
        if (key == "max_file_bytes") c.limits.max_file_bytes = value.get<uint64_t>();
        else if (key == "max_json_depth") c.limits.max_json_depth = value.get<uint32_t>();
        else if (key == "max_vertices") c.limits.max_vertices = value.get<uint64_t>();
        else if (key == "max_triangles") c.limits.max_triangles = value.get<uint64_t>();
        else if (key == "max_node_depth") c.limits.max_node_depth = value.get<uint32_t>();
        else c.expected = "expected.json: unknown limit '" + key + "'";  // fails the case, naming the key
      }
    } else {
      c.expected = "expected.json: the entry is neither a string nor {\"error\": ..., \"limits\": ...}";
    }
    cases.push_back(std::move(c));
  }
  return cases;
}

// gtest prints parameters on failure: the file name, not the struct's bytes.
void PrintTo(const CorpusCase& c, std::ostream* os) { *os << c.file; }

bool is_case_file(const fs::path& path) { return path.extension() == ".gltf" || path.extension() == ".glb"; }

// Silences the loader's warnings (none should come before an error, but tinygltf may warn).
class QuietLog {
 public:
  QuietLog() : previous_(set_log_sink([](LogLevel, std::string_view) {})) {}
  ~QuietLog() { set_log_sink(std::move(previous_)); }

 private:
  LogSink previous_;
};

class GltfCorpus : public ::testing::TestWithParam<CorpusCase> {};

TEST_P(GltfCorpus, FailsWithTheExpectedInputError) {
  const CorpusCase& c = GetParam();
  const fs::path path = corpus_dir() / c.file;
  ASSERT_TRUE(fs::exists(path)) << path << " is listed in expected.json but missing: rerun make_corpus.py";
  QuietLog quiet;
  try {
    const Scene scene = load_gltf(path.string(), c.limits);
    ADD_FAILURE() << c.file << " loaded (" << scene.triangles.size() << " triangles), expected an InputError containing \"" << c.expected << "\"";
  } catch (const InputError& e) {
    const std::string message = e.what();
    EXPECT_NE(message.find(c.file), std::string::npos) << "the message does not name the file:\n  " << message;
    EXPECT_NE(message.find(c.expected), std::string::npos) << "expected \"" << c.expected << "\" in:\n  " << message;
  } catch (const std::exception& e) {
    ADD_FAILURE() << c.file << " threw something other than sgb::InputError: " << e.what();
  }
}

std::string case_name(const ::testing::TestParamInfo<CorpusCase>& info) {
  std::string name = info.param.file;
  for (char& ch : name)
    if (!std::isalnum(static_cast<unsigned char>(ch))) ch = '_';
  return name;
}

INSTANTIATE_TEST_SUITE_P(Files, GltfCorpus, ::testing::ValuesIn(corpus_cases()), case_name);

TEST(GltfCorpusIndex, ListsEveryFile) {
  const std::vector<CorpusCase> cases = corpus_cases();
  ASSERT_GE(cases.size(), 24u) << "expected.json in " << corpus_dir() << " is missing, malformed or too small";
  std::vector<std::string> listed;
  for (const CorpusCase& c : cases) listed.push_back(c.file);
  std::vector<std::string> unlisted;
  for (const auto& entry : fs::directory_iterator(corpus_dir())) {
    if (!entry.is_regular_file() || !is_case_file(entry.path())) continue;
    const std::string name = entry.path().filename().string();
    if (std::find(listed.begin(), listed.end(), name) == listed.end()) unlisted.push_back(name);
  }
  for (const std::string& name : unlisted) ADD_FAILURE() << name << " is in the corpus folder but not in expected.json (no silent skips)";
  for (const std::string& name : listed) {
    EXPECT_TRUE(fs::is_regular_file(corpus_dir() / name)) << name << " is listed in expected.json but not in the folder";
    EXPECT_TRUE(is_case_file(name)) << name << ": corpus cases are .gltf or .glb files";
  }
}

}  // namespace
}  // namespace sgb
