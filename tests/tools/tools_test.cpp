// The command-line tools as people and scripts use them: exit codes, usage on bad flags, the
// EXR that render writes (with its metadata) and the table and JSON of time.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "image/image_io.h"

namespace sgb {
namespace {

namespace fs = std::filesystem;

struct ToolRun {
  int exit_code = -1;
  std::string output;  // stdout and stderr
};

ToolRun run(const std::string& command) {
  ToolRun r;
  std::FILE* p = ::popen((command + " 2>&1").c_str(), "r");
  if (!p) return r;
  std::array<char, 4096> buf;
  size_t n;
  while ((n = std::fread(buf.data(), 1, buf.size(), p)) > 0) r.output.append(buf.data(), n);
  int status = ::pclose(p);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

std::string out_dir() {
  fs::path d = fs::path(SGB_TEST_OUTPUT_DIR) / "tools";
  fs::create_directories(d);
  return d.string();
}

const std::string kRender = SGB_RENDER_EXE;
const std::string kTime = SGB_TIME_EXE;

TEST(RenderTool, UnknownFlagGivesErrorUsageAndExitCode2) {
  ToolRun r = run(kRender + " --no-such-flag");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("--no-such-flag"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("Usage"), std::string::npos) << r.output;
}

TEST(RenderTool, BadValuesGiveExitCode2) {
  for (const char* args : {" --width 0", " --width abc", " --height 99999", " --exposure 1000"}) {
    ToolRun r = run(kRender + args);
    EXPECT_EQ(r.exit_code, 2) << args << "\n" << r.output;
  }
}

TEST(RenderTool, MissingSceneFileIsNamedAndLeavesNoOutput) {
  const std::string out = out_dir() + "/never.exr";
  fs::remove(out);
  ToolRun r = run(kRender + " --scene /no/such/scene.json --out " + out);
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("/no/such/scene.json"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(out));
}

TEST(RenderTool, WritesAnExrWithSettingsAndPassTimes) {
  const std::string out = out_dir() + "/paper_small.exr";
  const std::string png = out_dir() + "/paper_small.png";
  fs::remove(out);
  fs::remove(png);
  ToolRun r = run(kRender + " --scene " + SGB_SCENES_DIR + "/paper.json --width 64 --height 48 --validation --out " + out +
              " --preview " + png);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("wrote " + out), std::string::npos) << r.output;
  ASSERT_TRUE(fs::exists(out));
  EXPECT_TRUE(fs::exists(png));
  ExrContents exr = read_exr(out);
  EXPECT_EQ(exr.image.width, 64u);
  EXPECT_EQ(exr.image.height, 48u);
  bool has_settings = false, has_pass_time = false;
  for (const ImageAttribute& a : exr.metadata) {
    if (a.name == "sgbounce:settings") {
      has_settings = true;
      auto j = nlohmann::json::parse(a.s);
      EXPECT_EQ(j["width"], 64);
      EXPECT_EQ(j["height"], 48);
    }
    if (a.name == "render:passMs:gbuffer") has_pass_time = true;
  }
  EXPECT_TRUE(has_settings);
  EXPECT_TRUE(has_pass_time);
  // The G-buffer comes along as AOV layers, and the geometry is where the camera looks.
  for (const char* name : {"R", "A", "P.X", "N.Z", "Ng.Y", "Z", "albedo.G", "triangle_id", "material_id", "bary.V"})
    EXPECT_NE(std::find(exr.channel_names.begin(), exr.channel_names.end(), name), exr.channel_names.end()) << name;
  const size_t id = size_t(std::find(exr.channel_names.begin(), exr.channel_names.end(), "triangle_id") - exr.channel_names.begin());
  ASSERT_LT(id, exr.channel_names.size());
  EXPECT_GE(exr.image.at(32, 40, uint32_t(id)), 0.0f) << "the floor below the image centre";
  EXPECT_EQ(exr.image.at(32, 2, uint32_t(id)), -1.0f) << "the sky at the top";
}

TEST(RenderTool, NoAovsWritesRadianceOnly) {
  const std::string out = out_dir() + "/paper_no_aovs.exr";
  fs::remove(out);
  ToolRun r = run(kRender + " --scene " + SGB_SCENES_DIR + "/paper.json --width 32 --height 24 --no-aovs --out " + out);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  ExrContents exr = read_exr(out);
  EXPECT_EQ(exr.channel_names, (std::vector<std::string>{"R", "G", "B", "A"}));
}

TEST(RenderTool, BadGltfInManifestIsNamedAndLeavesNoOutput) {
  const std::string dir = out_dir() + "/bad_gltf";
  fs::create_directories(dir);
  {
    std::ofstream(dir + "/broken.gltf") << "{ \"asset\": { \"version\": \"2.0\" }, \"meshes\": [ { \"primitives\": [ { \"attributes\": { \"POSITION\": 7 } } ] } ] }";
    std::ofstream(dir + "/scene.json") << "{ \"gltf\": \"broken.gltf\", \"environment\": { \"file\": \"" << SGB_SCENES_DIR
                                       << "/kloofendal_overcast_1k.hdr\" } }";
  }
  const std::string out = dir + "/never.exr";
  fs::remove(out);
  ToolRun r = run(kRender + " --scene " + dir + "/scene.json --out " + out);
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("broken.gltf"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("accessor"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(out));
}

TEST(TimeTool, PrintsPerPassTimesAndWritesJson) {
  const std::string json_path = out_dir() + "/time.json";
  fs::remove(json_path);
  ToolRun r = run(kTime + " --scene " + SGB_SCENES_DIR + "/paper.json --width 64 --height 48 --frames 3 --warmup 1 --validation --json " +
              json_path);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("gbuffer"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("fps"), std::string::npos) << r.output;
  std::ifstream f(json_path);
  ASSERT_TRUE(f) << json_path;
  nlohmann::json j = nlohmann::json::parse(f);
  ASSERT_TRUE(j["passes"].is_array());
  bool found = false;
  for (const auto& p : j["passes"]) {
    if (p["name"] == "gbuffer") {
      found = true;
      EXPECT_GT(p["gpu_ms"]["median"].get<double>(), 0.0);
      EXPECT_LE(p["gpu_ms"]["min"].get<double>(), p["gpu_ms"]["median"].get<double>());
      EXPECT_LE(p["gpu_ms"]["median"].get<double>(), p["gpu_ms"]["max"].get<double>());
    }
  }
  EXPECT_TRUE(found) << j.dump(2);
  EXPECT_EQ(j["culled"][0], "tonemap-preview");
}

}  // namespace
}  // namespace sgb
