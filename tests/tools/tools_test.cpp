// The command-line tools as people and scripts use them: exit codes, usage on bad flags, the
// EXR that render writes (with its metadata), the table and JSON of time, and compare's numbers,
// error image and exit codes, and the reference path tracer's EXR, determinism, cache and flags.
#include <fmt/format.h>
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <OpenImageIO/imageio.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <limits>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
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
const std::string kCompare = SGB_COMPARE_EXE;
const std::string kReference = SGB_REFERENCE_EXE;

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
  ToolRun r = run(kRender + " --scene " + SGB_SCENES_DIR + "/paper.json --mode gbuffer --width 64 --height 48 --validation --out " + out +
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
  ToolRun r = run(kRender + " --scene " + SGB_SCENES_DIR + "/paper.json --mode gbuffer --width 32 --height 24 --no-aovs --out " + out);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  ExrContents exr = read_exr(out);
  EXPECT_EQ(exr.channel_names, (std::vector<std::string>{"R", "G", "B", "A"}));
}

// Antialiasing and progressive stills from the command line (issue 24): the aaSamples layer and
// the header by default (adaptive); --aa off leaves both out; --accumulate adds the variance and
// the frame count and is deterministic; --no-background makes the sky black with alpha 0.
TEST(RenderTool, AntialiasingAccumulationAndNoBackground) {
  const std::string dir = out_dir() + "/antialiasing";
  fs::create_directories(dir);
  const std::string base = kRender + " --scene " + SGB_SCENES_DIR + "/paper.json --mode gbuffer --width 32 --height 24";
  const auto header = [](const ExrContents& exr, const std::string& name) {
    for (const ImageAttribute& a : exr.metadata)
      if (a.name == name) return a.type == ImageAttribute::Type::String ? a.s : std::to_string(a.i);
    return std::string("(missing)");
  };
  const auto has = [](const ExrContents& exr, const char* name) {
    return std::find(exr.channel_names.begin(), exr.channel_names.end(), name) != exr.channel_names.end();
  };
  ToolRun r = run(base + " --out " + dir + "/adaptive.exr");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  ExrContents exr = read_exr(dir + "/adaptive.exr");
  EXPECT_TRUE(has(exr, "aaSamples"));
  EXPECT_EQ(header(exr, "sgbounce:aa"), "adaptive");
  EXPECT_EQ(header(exr, "sgbounce:pixelSamples"), "4");
  EXPECT_EQ(header(exr, "sgbounce:pixelFilter"), "box");
  r = run(base + " --aa off --out " + dir + "/off.exr");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  exr = read_exr(dir + "/off.exr");
  EXPECT_FALSE(has(exr, "aaSamples"));
  EXPECT_EQ(header(exr, "sgbounce:pixelFilter"), "pixel-centre");

  for (const char* name : {"a", "b"}) {
    r = run(base + " --accumulate 3 --out " + dir + "/acc_" + name + ".exr");
    ASSERT_EQ(r.exit_code, 0) << r.output;
  }
  const ExrContents a = read_exr(dir + "/acc_a.exr"), b = read_exr(dir + "/acc_b.exr");
  EXPECT_TRUE(has(a, "variance.R") && has(a, "variance.B"));
  EXPECT_EQ(header(a, "sgbounce:accumulatedFrames"), "3");
  EXPECT_EQ(a.image.texels, b.image.texels) << "the same settings give the same accumulation";
  EXPECT_EQ(run(base + " --accumulate 2 --frames 1-2 --out " + dir + "/seq_####.exr").exit_code, 2);
  EXPECT_EQ(run(base + " --aa sometimes --out " + dir + "/never.exr").exit_code, 2);
  EXPECT_EQ(run(base + " --pixel-samples 0 --out " + dir + "/never.exr").exit_code, 2);
  EXPECT_FALSE(fs::exists(dir + "/never.exr"));

  r = run(base + " --no-background --out " + dir + "/nobg.exr");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  exr = read_exr(dir + "/nobg.exr");
  // The sky at the top: black, alpha 0; the floor below the centre: covered.
  for (uint32_t c = 0; c < 4; ++c) EXPECT_EQ(exr.image.at(16, 0, c), 0.0f) << c;
  EXPECT_EQ(exr.image.at(16, 20, 3), 1.0f);
}

// Determinism for any split (issue 24): 4 frames in one run equal 1 frame, then 3 more resumed
// from the state beside the EXR, bit for bit (radiance, variance, sub-sample counts); other
// settings do not resume that state, a damaged state is an error that writes nothing.
TEST(RenderTool, ResumedAccumulationEqualsOneRun) {
  const std::string dir = out_dir() + "/resume";
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string base = kRender + " --scene " + SGB_SCENES_DIR +
                           "/paper.json --mode direct --bake off --lobes 8 --width 32 --height 24 --no-aovs";
  ToolRun r = run(base + " --accumulate 4 --out " + dir + "/once.exr");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const std::string split = dir + "/split.exr";
  r = run(base + " --accumulate 1 --resume --out " + split);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("accumulating from frame 0"), std::string::npos) << r.output;
  ASSERT_TRUE(fs::exists(split + ".accum"));
  EXPECT_NE(read_exr(split).image.texels, read_exr(dir + "/once.exr").image.texels) << "1 frame is not 4";
  r = run(base + " --accumulate 4 --resume --out " + split);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("1 frame(s) so far"), std::string::npos) << r.output;
  const ExrContents once = read_exr(dir + "/once.exr"), resumed = read_exr(split);
  ASSERT_EQ(once.image.texels.size(), resumed.image.texels.size());
  EXPECT_EQ(once.image.texels, resumed.image.texels) << "4 frames in one run and 1 + 3 resumed";
  double energy = 0.0;
  for (float v : once.image.texels) energy += v;
  EXPECT_GT(energy, 0.0) << "the direct light is shaded (a black image would compare equal trivially)";
  // Already 4 frames: asking for 4 again is an error and leaves the image as it was.
  r = run(base + " --accumulate 4 --resume --out " + split);
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_EQ(read_exr(split).image.texels, once.image.texels);
  // Another seed is other settings: it starts again.
  r = run(base + " --seed 9 --accumulate 2 --resume --out " + split);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("made with other settings"), std::string::npos) << r.output;
  // A damaged state: a clear error, nothing written.
  fs::resize_file(split + ".accum", 40);
  fs::remove(split);
  r = run(base + " --seed 9 --accumulate 3 --resume --out " + split);
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("truncated"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(split));
  EXPECT_EQ(run(base + " --resume --out " + split).exit_code, 2) << "--resume without --accumulate";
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
  ToolRun r = run(kTime + " --scene " + SGB_SCENES_DIR + "/paper.json --mode gbuffer --width 64 --height 48 --frames 3 --warmup 1 --validation --json " +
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

// ---------------------------------------------------------------------------------------------
// compare

// A fresh folder for one compare test.
std::string compare_dir(const std::string& name) {
  const fs::path d = fs::path(out_dir()) / "compare" / name;
  fs::remove_all(d);
  fs::create_directories(d);
  return d.string();
}

ImageF filled(uint32_t w, uint32_t h, const std::vector<float>& pixel) {
  ImageF image(w, h, uint32_t(pixel.size()));
  for (size_t i = 0; i < image.texels.size(); ++i) image.texels[i] = pixel[i % pixel.size()];
  return image;
}

// The width and height in a PNG's IHDR chunk (bytes 16..23, big-endian), 0x0 when it is not a PNG.
std::pair<uint32_t, uint32_t> png_size(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  std::array<unsigned char, 24> h{};
  if (!f.read(reinterpret_cast<char*>(h.data()), h.size())) return {0, 0};
  if (h[1] != 'P' || h[2] != 'N' || h[3] != 'G') return {0, 0};
  const auto be32 = [&](size_t i) { return uint32_t(h[i]) << 24 | uint32_t(h[i + 1]) << 16 | uint32_t(h[i + 2]) << 8 | h[i + 3]; };
  return {be32(16), be32(20)};
}

bool contains(const std::string& haystack, const std::string& needle) { return haystack.find(needle) != std::string::npos; }

// Reference: 8x4, RGBA 1 everywhere; test: R = 1.1, and an alpha that differs wildly (compare's default
// channels are R, G, B, so it must not count). relMSE of R: 0.1^2 / (1 + 0.01) = 0.00990099; of R, G, B
// together a third of that.
struct ComparePair {
  std::string test, reference;
};
ComparePair write_compare_pair(const std::string& dir) {
  ComparePair p{dir + "/test.exr", dir + "/reference.exr"};
  write_exr(p.test, filled(8, 4, {1.1f, 1.0f, 1.0f, 0.0f}),
            {ImageAttribute::integer("sgbounce:spp", 16), ImageAttribute::string("sgbounce:scene", "paper")});
  write_exr(p.reference, filled(8, 4, {1.0f, 1.0f, 1.0f, 1.0f}),
            {ImageAttribute::integer("sgbounce:reference:spp", 4096), ImageAttribute::real("cycles:samples", 512.0)});
  return p;
}

TEST(CompareTool, PrintsMetricsAndSampleMetadataAndWritesTheErrorImageAndJson) {
  const std::string dir = compare_dir("basic");
  const ComparePair p = write_compare_pair(dir);
  const std::string png = dir + "/error.png", json_path = dir + "/metrics.json";
  ToolRun r = run(kCompare + " " + p.test + " " + p.reference + " --error-image " + png + " --json " + json_path);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(contains(r.output, "0.00990099")) << r.output;  // relMSE of R
  EXPECT_TRUE(contains(r.output, "0.00330033")) << r.output;  // relMSE of R, G, B
  EXPECT_TRUE(contains(r.output, "test sgbounce:spp = 16")) << r.output;
  EXPECT_TRUE(contains(r.output, "reference sgbounce:reference:spp = 4096")) << r.output;
  EXPECT_TRUE(contains(r.output, "reference cycles:samples = 512")) << r.output;
  EXPECT_FALSE(contains(r.output, "sgbounce:scene")) << "only sample-count metadata is printed\n" << r.output;
  EXPECT_TRUE(contains(r.output, "colour scale: 0.001 (black) .. 1 (white)")) << r.output;
  EXPECT_TRUE(contains(r.output, "wrote error image " + png)) << r.output;

  // The image, a 2-row gap and a 12-row colour bar.
  EXPECT_EQ(png_size(png), (std::pair<uint32_t, uint32_t>{8, 4 + 2 + 12}));

  std::ifstream f(json_path);
  ASSERT_TRUE(f) << json_path;
  const nlohmann::json j = nlohmann::json::parse(f);
  ASSERT_EQ(j["channels"].size(), 3u) << j.dump(2);
  EXPECT_EQ(j["channels"][0]["name"], "R");
  EXPECT_NEAR(j["channels"][0]["rel_mse"].get<double>(), 0.01 / 1.01, 1e-6);
  EXPECT_NEAR(j["channels"][0]["rmse"].get<double>(), 0.1, 1e-6);
  EXPECT_NEAR(j["channels"][0]["max_abs"].get<double>(), 0.1, 1e-6);
  EXPECT_EQ(j["channels"][1]["rel_mse"].get<double>(), 0.0);
  EXPECT_NEAR(j["total"]["rel_mse"].get<double>(), 0.01 / 1.01 / 3.0, 1e-6);
  EXPECT_NEAR(j["total"]["mean_rel_error"].get<double>(), 0.1 / 1.01 / 3.0, 1e-6);
  EXPECT_EQ(j["pixels"], 32);
  EXPECT_EQ(j["non_finite"], 0);
  EXPECT_EQ(j["test"]["sample_metadata"]["sgbounce:spp"], 16);
  EXPECT_EQ(j["reference"]["sample_metadata"]["sgbounce:reference:spp"], 4096);
  EXPECT_EQ(j["error_image"]["metric"], "relative");
  EXPECT_EQ(j["error_image"]["lower"].get<double>(), 1e-3);
  EXPECT_TRUE(j["passed"].get<bool>());
}

TEST(CompareTool, TotalRelMseAboveTheThresholdGivesExitCode3) {
  const std::string dir = compare_dir("threshold");
  const ComparePair p = write_compare_pair(dir);
  const std::string json_path = dir + "/metrics.json";
  ToolRun over = run(kCompare + " " + p.test + " " + p.reference + " --threshold-relmse 0.001 --json " + json_path);
  EXPECT_EQ(over.exit_code, 3) << over.output;
  EXPECT_TRUE(contains(over.output, "above the threshold")) << over.output;
  std::ifstream f(json_path);
  ASSERT_TRUE(f) << "the JSON is written even over the threshold";
  EXPECT_FALSE(nlohmann::json::parse(f)["passed"].get<bool>());

  ToolRun within = run(kCompare + " " + p.test + " " + p.reference + " --threshold-relmse 0.004");
  EXPECT_EQ(within.exit_code, 0) << within.output;
  EXPECT_TRUE(contains(within.output, "within the threshold")) << within.output;
  EXPECT_TRUE(contains(run(kCompare + " --help").output, "3 total relMSE above --threshold-relmse"));
}

TEST(CompareTool, MatchesChannelsByNameAndRestrictsToTheMask) {
  const std::string dir = compare_dir("channels_mask");
  // The AOV sits at another index in each file (the reference also has A), so only matching by name
  // pairs it correctly: diffuse.R differs by 0.5 against 1 (relMSE 0.25 / 1.01), R by nothing.
  const std::string test = dir + "/test.exr", reference = dir + "/reference.exr";
  write_exr(test, filled(4, 2, {1.0f, 1.0f, 1.0f, 1.5f}), {}, ExrWriteOptions{false, {"R", "G", "B", "diffuse.R"}});
  write_exr(reference, filled(4, 2, {1.0f, 1.0f, 1.0f, 9.0f, 1.0f}), {},
            ExrWriteOptions{false, {"R", "G", "B", "A", "diffuse.R"}});
  const std::string json_path = dir + "/metrics.json";
  ToolRun r = run(kCompare + " " + test + " " + reference + " --channels diffuse.R,R --json " + json_path);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  nlohmann::json j = nlohmann::json::parse(std::ifstream(json_path));
  ASSERT_EQ(j["channels"].size(), 2u);
  EXPECT_EQ(j["channels"][0]["name"], "diffuse.R");
  EXPECT_NEAR(j["channels"][0]["rel_mse"].get<double>(), 0.25 / 1.01, 1e-6);
  EXPECT_EQ(j["channels"][1]["rel_mse"].get<double>(), 0.0);

  // Without R, G, B in both, the default is every channel the files share.
  const std::string aov_only = dir + "/aov_only.exr";
  write_exr(aov_only, filled(4, 2, {1.0f}), {}, ExrWriteOptions{false, {"diffuse.R"}});
  r = run(kCompare + " " + test + " " + aov_only + " --json " + json_path);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  j = nlohmann::json::parse(std::ifstream(json_path));
  ASSERT_EQ(j["channels"].size(), 1u);
  EXPECT_EQ(j["channels"][0]["name"], "diffuse.R");

  // A mask in its second channel that keeps the left half, where the test differs; the right half
  // (outside) would add a huge error.
  ImageF test_rgb = filled(4, 2, {1.0f, 1.0f, 1.0f});
  ImageF mask(4, 2, 2);
  for (uint32_t y = 0; y < 2; ++y)
    for (uint32_t x = 0; x < 4; ++x) {
      test_rgb.at(x, y, 0) = x < 2 ? 1.1f : 100.0f;
      mask.at(x, y, 0) = 0.0f;  // channel "junk": would exclude everything
      mask.at(x, y, 1) = x < 2 ? 1.0f : 0.0f;
    }
  const std::string masked_test = dir + "/masked_test.exr", mask_path = dir + "/mask.exr";
  write_exr(masked_test, test_rgb);
  write_exr(mask_path, mask, {}, ExrWriteOptions{false, {"junk", "keep"}});
  const std::string png = dir + "/masked.png";
  r = run(kCompare + " " + masked_test + " " + reference + " --mask " + mask_path + " --mask-channel keep --json " +
          json_path + " --error-image " + png + " --metric signed");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(contains(r.output, "4 of 8 pixels included")) << r.output;
  j = nlohmann::json::parse(std::ifstream(json_path));
  EXPECT_EQ(j["pixels"], 4);
  EXPECT_NEAR(j["channels"][0]["rel_mse"].get<double>(), 0.01 / 1.01, 1e-6);
  EXPECT_EQ(j["mask"]["channel"], "keep");
  EXPECT_EQ(j["error_image"]["metric"], "signed");
  EXPECT_EQ(png_size(png), (std::pair<uint32_t, uint32_t>{4, 2 + 2 + 12}));

  // Its first channel is the default, and it excludes every pixel: an input error.
  r = run(kCompare + " " + masked_test + " " + reference + " --mask " + mask_path);
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_TRUE(contains(r.output, "'junk' is > 0.5 nowhere")) << r.output;
}

TEST(CompareTool, BadInputExitsWith2AndWritesNothing) {
  const std::string dir = compare_dir("bad_input");
  const ComparePair p = write_compare_pair(dir);
  const std::string small = dir + "/small.exr", text = dir + "/text.exr", png = dir + "/never.png",
                    json_path = dir + "/never.json";
  write_exr(small, filled(4, 4, {1.0f, 1.0f, 1.0f}));
  std::ofstream(text) << "not an image\n";
  const std::string outputs = " --error-image " + png + " --json " + json_path;
  struct Case {
    std::string args, expected;
  };
  const std::vector<Case> cases = {
      {p.test + " " + small, "is 4x4"},                                    // size mismatch
      {p.test + " " + p.reference + " --channels R,Z", "channel 'Z' is not in the test"},
      {p.test + " " + dir + "/missing.exr", "does not exist"},
      {text + " " + p.reference, "not a valid OpenEXR file"},
      {p.test + " " + p.reference + " --mask " + small, "mask"},           // mask of another size
      {p.test + " " + p.reference + " --mask " + p.reference + " --mask-channel Q", "channel 'Q' is not in the mask"},
      {p.test + " " + p.reference + " --metric squared", "--metric"},
      {p.test + " " + p.reference + " --range 1 0.5", "0 < LO < HI"},
      {p.test + " " + p.reference + " --range 0 1", "0 < LO < HI"},
      {p.test + " " + p.reference + " --threshold-relmse -1", "--threshold-relmse"},
      {p.test, "reference"},                                               // missing positional
  };
  for (const Case& c : cases) {
    ToolRun r = run(kCompare + " " + c.args + outputs);
    EXPECT_EQ(r.exit_code, 2) << c.args << "\n" << r.output;
    EXPECT_TRUE(contains(r.output, c.expected)) << "expected \"" << c.expected << "\" for " << c.args << "\n" << r.output;
    EXPECT_FALSE(fs::exists(png)) << c.args;
    EXPECT_FALSE(fs::exists(json_path)) << c.args;
  }
  ToolRun r = run(kCompare + " " + p.test + " " + p.reference + " --error-image " + dir + "/error.jpg");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_TRUE(contains(r.output, ".png")) << r.output;
  // Nothing but the inputs is left, temporary files included.
  std::vector<std::string> names;
  for (const auto& entry : fs::directory_iterator(dir)) names.push_back(entry.path().filename().string());
  std::sort(names.begin(), names.end());
  EXPECT_EQ(names, (std::vector<std::string>{"reference.exr", "small.exr", "test.exr", "text.exr"}));
}


// The RGB bytes of a PNG, row 0 at the top (empty when OIIO cannot read it).
std::vector<uint8_t> png_rgb(const std::string& path, uint32_t& width, uint32_t& height) {
  auto in = OIIO::ImageInput::open(path);
  if (!in) return {};
  const OIIO::ImageSpec& spec = in->spec();
  width = uint32_t(spec.width);
  height = uint32_t(spec.height);
  std::vector<uint8_t> bytes(size_t(width) * height * 3);
  if (spec.nchannels < 3 || !in->read_image(0, 0, 0, 3, OIIO::TypeUInt8, bytes.data())) return {};
  return bytes;
}

// The line of compare's table that starts with `name`.
std::string table_row(const std::string& output, const std::string& name) {
  std::istringstream lines(output);
  for (std::string line; std::getline(lines, line);)
    if (line.rfind(name + " ", 0) == 0) return line;
  return {};
}

TEST(CompareTool, NonFiniteTestTexelsAreCountedAsErrorsAndShownMagenta) {
  const std::string dir = compare_dir("non_finite_test");
  const ComparePair p = write_compare_pair(dir);
  ImageF test = filled(8, 4, {1.1f, 1.0f, 1.0f, 0.0f});
  test.at(3, 1, 0) = std::numeric_limits<float>::quiet_NaN();
  test.at(6, 2, 2) = std::numeric_limits<float>::infinity();
  const std::string nan_test = dir + "/nan_test.exr";
  write_exr(nan_test, test);
  const std::string png = dir + "/error.png", json_path = dir + "/metrics.json";
  ToolRun r = run(kCompare + " " + nan_test + " " + p.reference + " --threshold-relmse 1 --error-image " + png +
                  " --json " + json_path);
  EXPECT_EQ(r.exit_code, 3) << "NaN never passes a threshold\n" << r.output;
  EXPECT_TRUE(contains(r.output, "non-finite test texels: 2")) << r.output;
  const std::string total = table_row(r.output, "total");
  ASSERT_FALSE(total.empty()) << r.output;
  // RMSE, relMSE, mean relative error and max abs error are all infinite.
  std::istringstream fields(total);
  std::string name, rmse, rel_mse, mean_rel, max_abs;
  fields >> name >> rmse >> rel_mse >> mean_rel >> max_abs;
  EXPECT_EQ(rel_mse, "inf") << total;
  EXPECT_EQ(rmse, "inf") << total;
  EXPECT_EQ(max_abs, "inf") << total;
  // G has no bad texel: its metrics stay finite (relMSE 0).
  EXPECT_FALSE(contains(table_row(r.output, "G"), "inf")) << r.output;
  EXPECT_TRUE(contains(r.output, "above the threshold")) << r.output;

  std::ifstream f(json_path);
  ASSERT_TRUE(f) << json_path;
  const nlohmann::json j = nlohmann::json::parse(f);
  EXPECT_EQ(j["non_finite"], 2);
  EXPECT_TRUE(j["total"]["rel_mse"].is_null()) << j.dump(2);
  EXPECT_FALSE(j["passed"].get<bool>());

  uint32_t w = 0, h = 0;
  const std::vector<uint8_t> rgb = png_rgb(png, w, h);
  ASSERT_EQ(rgb.size(), size_t(8) * (4 + 2 + 12) * 3) << png;
  const auto is_magenta = [&](uint32_t x, uint32_t y) {
    const uint8_t* px = &rgb[(size_t(y) * w + x) * 3];
    return px[0] == 255 && px[1] == 0 && px[2] == 255;
  };
  for (uint32_t y = 0; y < 4; ++y)
    for (uint32_t x = 0; x < 8; ++x)
      EXPECT_EQ(is_magenta(x, y), (x == 3 && y == 1) || (x == 6 && y == 2)) << "pixel (" << x << ", " << y << ")";

  // Without a threshold the comparison itself succeeds.
  r = run(kCompare + " " + nan_test + " " + p.reference);
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(contains(r.output, "non-finite test texels: 2")) << r.output;
}

TEST(CompareTool, NonFiniteReferenceIsAnInputErrorAndWritesNothing) {
  const std::string dir = compare_dir("non_finite_reference");
  const ComparePair p = write_compare_pair(dir);
  ImageF reference = filled(8, 4, {1.0f, 1.0f, 1.0f, 1.0f});
  reference.at(5, 2, 1) = std::numeric_limits<float>::quiet_NaN();
  const std::string nan_reference = dir + "/nan_reference.exr";
  write_exr(nan_reference, reference);
  const std::string png = dir + "/never.png", json_path = dir + "/never.json";
  ToolRun r = run(kCompare + " " + p.test + " " + nan_reference + " --error-image " + png + " --json " + json_path);
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_TRUE(contains(r.output, nan_reference)) << r.output;
  EXPECT_TRUE(contains(r.output, "a reference must be finite")) << r.output;
  EXPECT_TRUE(contains(r.output, "pixel (5, 2), channel 'G'")) << r.output;
  EXPECT_FALSE(fs::exists(png));
  EXPECT_FALSE(fs::exists(json_path));
  // A non-finite mask is rejected too.
  r = run(kCompare + " " + p.test + " " + p.reference + " --mask " + nan_reference + " --json " + json_path);
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_TRUE(contains(r.output, "NaN or Inf")) << r.output;
  EXPECT_FALSE(fs::exists(json_path));
}

// ---------------------------------------------------------------------------------------------
// reference (the CPU path tracer). Tiny images and few samples keep each run well under a second
// of tracing; every run names a cache folder under the test output, never ~/.cache.

// A fresh folder for one reference test.
std::string reference_dir(const std::string& name) {
  const fs::path d = fs::path(out_dir()) / "reference" / name;
  fs::remove_all(d);
  fs::create_directories(d);
  return d.string();
}

const std::string kReferenceScene = std::string(SGB_SCENES_DIR) + "/bunny.json";

// reference on the bunny at 24x16 with `args` added.
ToolRun run_reference(const std::string& args) {
  return run(kReference + " --scene " + kReferenceScene + " --width 24 --height 16 " + args);
}

const ImageAttribute* attribute(const ExrContents& exr, const std::string& name) {
  for (const ImageAttribute& a : exr.metadata)
    if (a.name == name) return &a;
  return nullptr;
}

// The R, G, B channels by name, pixel after pixel.
std::vector<float> rgb_of(const ExrContents& exr) {
  std::vector<uint32_t> index;
  for (const char* name : {"R", "G", "B"}) {
    const auto it = std::find(exr.channel_names.begin(), exr.channel_names.end(), name);
    EXPECT_NE(it, exr.channel_names.end()) << name;
    index.push_back(it == exr.channel_names.end() ? 0u : uint32_t(it - exr.channel_names.begin()));
  }
  std::vector<float> rgb;
  for (uint32_t y = 0; y < exr.image.height; ++y)
    for (uint32_t x = 0; x < exr.image.width; ++x)
      for (uint32_t c : index) rgb.push_back(exr.image.at(x, y, c));
  return rgb;
}

bool bit_identical(const std::vector<float>& a, const std::vector<float>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0;
}

std::vector<std::string> file_names(const std::string& dir) {
  std::vector<std::string> names;
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return names;
  for (const auto& entry : fs::directory_iterator(dir)) names.push_back(entry.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

TEST(ReferenceTool, WritesAnExrWithEstimateVarianceCoverageAndHeader) {
  const std::string dir = reference_dir("basic");
  const std::string out = dir + "/bunny.exr";
  ToolRun r = run_reference("--spp 4 --seed 7 --mode direct --cache-dir " + dir + "/cache --out " + out);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(contains(r.output, "wrote " + out)) << r.output;
  ASSERT_TRUE(fs::exists(out));
  const ExrContents exr = read_exr(out);
  EXPECT_EQ(exr.image.width, 24u);
  EXPECT_EQ(exr.image.height, 16u);
  std::vector<std::string> channels = exr.channel_names;
  std::sort(channels.begin(), channels.end());
  EXPECT_EQ(channels, (std::vector<std::string>{"B", "G", "R", "coverage", "variance.B", "variance.G", "variance.R"}));

  const ImageAttribute* spp = attribute(exr, "sgbounce:reference:spp");
  ASSERT_NE(spp, nullptr);
  EXPECT_EQ(spp->type, ImageAttribute::Type::Int);
  EXPECT_EQ(spp->i, 4);
  const ImageAttribute* mode = attribute(exr, "sgbounce:reference:mode");
  ASSERT_NE(mode, nullptr);
  EXPECT_EQ(mode->s, "direct");
  const ImageAttribute* seed = attribute(exr, "sgbounce:reference:seed");
  ASSERT_NE(seed, nullptr);
  EXPECT_EQ(seed->s, "7");
  const ImageAttribute* time_ms = attribute(exr, "sgbounce:reference:time_ms");
  ASSERT_NE(time_ms, nullptr);
  EXPECT_EQ(time_ms->type, ImageAttribute::Type::Float);
  EXPECT_GE(time_ms->f, 0.0);
  const ImageAttribute* rays = attribute(exr, "sgbounce:reference:rays");
  ASSERT_NE(rays, nullptr);
  // Pixel-centre camera rays are traced once per pixel (not per sample), then shadow and bounce rays.
  EXPECT_GT(rays->f, 24.0 * 16.0) << "at least one camera ray per pixel, and more where the bunny is";
  const ImageAttribute* version = attribute(exr, "sgbounce:version");
  ASSERT_NE(version, nullptr);
  EXPECT_FALSE(version->s.empty());

  // The bunny sits in the middle of the frame against the sky: coverage is 1 there, 0 in a corner,
  // and the estimate is positive (the sky is seen or reflected everywhere).
  const uint32_t coverage = uint32_t(std::find(exr.channel_names.begin(), exr.channel_names.end(), "coverage") -
                                     exr.channel_names.begin());
  EXPECT_EQ(exr.image.at(12, 8, coverage), 1.0f);
  EXPECT_EQ(exr.image.at(0, 0, coverage), 0.0f);
  for (float v : rgb_of(exr)) EXPECT_GE(v, 0.0f);
}

// The box filter is the default; --pixel-centre is named in the header and in the cache key (a
// pixel-centre render is never answered with a filtered one), and gives 0/1 coverage.
TEST(ReferenceTool, PixelFilterIsInTheHeaderAndTheCacheKey) {
  const std::string dir = reference_dir("filter");
  const std::string cache = " --cache-dir " + dir + "/cache";
  ToolRun box = run_reference("--spp 4 --mode direct" + cache + " --out " + dir + "/box.exr");
  ASSERT_EQ(box.exit_code, 0) << box.output;
  ToolRun centre = run_reference("--spp 4 --mode direct --pixel-centre" + cache + " --out " + dir + "/centre.exr");
  ASSERT_EQ(centre.exit_code, 0) << centre.output;
  EXPECT_FALSE(contains(centre.output, "from the cache")) << centre.output;
  const ExrContents b = read_exr(dir + "/box.exr"), c = read_exr(dir + "/centre.exr");
  ASSERT_NE(attribute(b, "sgbounce:reference:filter"), nullptr);
  EXPECT_EQ(attribute(b, "sgbounce:reference:filter")->s, "box");
  EXPECT_EQ(attribute(c, "sgbounce:reference:filter")->s, "pixel-centre");
  EXPECT_FALSE(bit_identical(rgb_of(b), rgb_of(c)));
  const uint32_t coverage = uint32_t(std::find(c.channel_names.begin(), c.channel_names.end(), "coverage") -
                                     c.channel_names.begin());
  bool fractional = false;
  for (uint32_t y = 0; y < 16; ++y)
    for (uint32_t x = 0; x < 24; ++x) {
      const float v = c.image.at(x, y, coverage);
      EXPECT_TRUE(v == 0.0f || v == 1.0f) << v;
      const float w = b.image.at(x, y, coverage);
      fractional = fractional || (w > 0.0f && w < 1.0f);
    }
  EXPECT_TRUE(fractional) << "the box filter's coverage is the share of a pixel's samples that hit";
  EXPECT_EQ(run_reference("--spp 4 --pixel-centre --jitter --out " + dir + "/never.exr").exit_code, 2);
}

TEST(ReferenceTool, SameSeedIsBitIdenticalAndAnotherSeedDiffers) {
  const std::string dir = reference_dir("seed");
  const std::string cache = " --cache-dir " + dir + "/cache";
  const std::string a = dir + "/a.exr", b = dir + "/b.exr", c = dir + "/c.exr";
  for (const auto& [out, seed] : {std::pair{a, "3"}, std::pair{b, "3"}, std::pair{c, "4"}}) {
    ToolRun r = run_reference(std::string("--spp 4 --no-cache --seed ") + seed + cache + " --out " + out);
    ASSERT_EQ(r.exit_code, 0) << r.output;
    EXPECT_FALSE(contains(r.output, "from the cache")) << r.output;
  }
  const std::vector<float> rgb_a = rgb_of(read_exr(a)), rgb_b = rgb_of(read_exr(b)), rgb_c = rgb_of(read_exr(c));
  ASSERT_EQ(rgb_a.size(), size_t(24) * 16 * 3);
  EXPECT_TRUE(bit_identical(rgb_a, rgb_b));
  EXPECT_FALSE(bit_identical(rgb_a, rgb_c)) << "seed 4 gives the same image as seed 3";
  EXPECT_TRUE(file_names(dir + "/cache").empty()) << "--no-cache wrote to the cache";
}

TEST(ReferenceTool, SecondIdenticalRunIsAnsweredFromTheCache) {
  const std::string dir = reference_dir("cache");
  const std::string cache = dir + "/cache";
  const std::string first = dir + "/first.exr", second = dir + "/second.exr";
  const std::string args = "--spp 4 --seed 5 --cache-dir " + cache;
  ToolRun r1 = run_reference(args + " --out " + first);
  ASSERT_EQ(r1.exit_code, 0) << r1.output;
  EXPECT_FALSE(contains(r1.output, "from the cache")) << r1.output;
  ToolRun r2 = run_reference(args + " --out " + second);
  ASSERT_EQ(r2.exit_code, 0) << r2.output;
  EXPECT_TRUE(contains(r2.output, "from the cache")) << r2.output;

  const ExrContents a = read_exr(first), b = read_exr(second);
  EXPECT_EQ(a.channel_names, b.channel_names);
  EXPECT_TRUE(bit_identical(a.image.texels, b.image.texels)) << "estimate, variance and coverage all come back";
  EXPECT_EQ(attribute(b, "sgbounce:reference:spp")->i, 4);
  EXPECT_EQ(attribute(a, "sgbounce:reference:cached")->i, 0);
  EXPECT_EQ(attribute(b, "sgbounce:reference:cached")->i, 1);

  const std::vector<std::string> names = file_names(cache);
  ASSERT_EQ(names.size(), 1u) << "one render, one cache entry, no temporary files";
  EXPECT_EQ(fs::path(names[0]).extension(), ".exr") << names[0];
  EXPECT_FALSE(contains(names[0], ".tmp")) << names[0];
}

TEST(ReferenceTool, TimeBudgetWithoutSppRendersAtLeastOneSampleAndIsNotCached) {
  const std::string dir = reference_dir("budget");
  const std::string cache = dir + "/cache";
  const std::string out = dir + "/budget.exr";
  for (int run_index = 0; run_index < 2; ++run_index) {
    fs::remove(out);
    ToolRun r = run_reference("--time-budget 0.3 --cache-dir " + cache + " --out " + out);
    ASSERT_EQ(r.exit_code, 0) << r.output;
    EXPECT_FALSE(contains(r.output, "from the cache")) << "run " << run_index << "\n" << r.output;
    ASSERT_TRUE(fs::exists(out));
    const ExrContents exr = read_exr(out);
    const ImageAttribute* spp = attribute(exr, "sgbounce:reference:spp");
    ASSERT_NE(spp, nullptr);
    EXPECT_GE(spp->i, 1);
    EXPECT_EQ(attribute(exr, "sgbounce:reference:key"), nullptr) << "a budgeted render has no cache key";
  }
  for (const std::string& name : file_names(cache))
    EXPECT_NE(fs::path(name).extension(), ".exr") << "a budgeted render was cached: " << name;
}

TEST(ReferenceTool, BadInputExitsWith2AndWritesNothing) {
  const std::string dir = reference_dir("bad_input");
  const std::string cache = " --cache-dir " + dir + "/cache";
  const std::string out = dir + "/never.exr";
  struct Case {
    std::string command, expected, never;  // `never`: a file that must not exist afterwards
  };
  const std::vector<Case> cases = {
      {kReference + " --scene " + kReferenceScene + " --width 24 --height 16 --spp 4 --mode bogus" + cache +
           " --out " + out,
       "direct, indirect, combined or full", out},
      {kReference + " --scene " + kReferenceScene + " --width 24 --height 16 --spp 4" + cache + " --out " + dir +
           "/never.png",
       ".exr", dir + "/never.png"},
      {kReference + " --scene " + dir + "/no_such_scene.json --width 24 --height 16 --spp 4" + cache + " --out " + out,
       dir + "/no_such_scene.json", out},
      {kReference + " --scene " + kReferenceScene + " --width 24 --height 16 --spp 4 --sampling bogus" + cache +
           " --out " + out,
       "mis, light or brdf", out},
  };
  for (const Case& c : cases) {
    ToolRun r = run(c.command);
    EXPECT_EQ(r.exit_code, 2) << c.command << "\n" << r.output;
    EXPECT_TRUE(contains(r.output, c.expected)) << "expected \"" << c.expected << "\" for " << c.command << "\n"
                                                << r.output;
    EXPECT_FALSE(fs::exists(c.never)) << c.command;
  }
  EXPECT_TRUE(file_names(dir + "/cache").empty()) << "nothing was rendered, so nothing was cached";
  // Nothing but the (possibly empty) cache folder is left, temporary files included.
  for (const std::string& name : file_names(dir)) EXPECT_EQ(name, "cache");
}

TEST(ReferenceTool, FullModeWithMaxDepthZeroIsRejected) {
  const std::string dir = reference_dir("max_depth");
  const std::string out = dir + "/never.exr";
  ToolRun r = run_reference("--spp 4 --mode full --max-depth 0 --cache-dir " + dir + "/cache --out " + out);
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_TRUE(contains(r.output, "--max-depth")) << r.output;
  EXPECT_FALSE(fs::exists(out));
}


// bake: the Embree bake (no Vulkan) of the bunny at tiny settings, always into a test cache.
const std::string kBake = SGB_BAKE_EXE;

std::string bake_dir(const std::string& name) {
  const fs::path d = fs::path(out_dir()) / "bake" / name;
  fs::remove_all(d);
  fs::create_directories(d);
  return d.string();
}

TEST(BakeTool, BakesPrintsTheSummaryAndAnswersTheRerunFromTheCache) {
  const std::string dir = bake_dir("basic");
  const std::string args = " --scene " + std::string(SGB_SCENES_DIR) + "/bunny.json --resolution 4 --terms 4 --device embree --cache " +
                           dir + "/cache";
  ToolRun r1 = run(kBake + args + " --out " + dir + "/copy.sgbbake");
  ASSERT_EQ(r1.exit_code, 0) << r1.output;
  for (const char* s : {"vertices 1839", "texels 16", "N_D 4", "explained variance", "residual ratio", "maps from the Embree CPU bake",
                        "pca ", "coefficients ", "section eigenvectors", "section coefficients", "wrote "})
    EXPECT_TRUE(contains(r1.output, s)) << s << "\n" << r1.output;
  EXPECT_FALSE(contains(r1.output, "from the cache")) << r1.output;
  EXPECT_TRUE(fs::exists(dir + "/copy.sgbbake"));
  const std::vector<std::string> names = file_names(dir + "/cache");
  ASSERT_EQ(names.size(), 1u) << "one bake, one entry, no temporary files";
  EXPECT_EQ(fs::path(names[0]).extension(), ".sgbbake");

  ToolRun r2 = run(kBake + args);
  ASSERT_EQ(r2.exit_code, 0) << r2.output;
  EXPECT_TRUE(contains(r2.output, "from the cache")) << r2.output;
  EXPECT_TRUE(contains(r2.output, "N_D 4")) << r2.output;
  EXPECT_EQ(file_names(dir + "/cache"), names);

  ToolRun shard = run(kBake + args + " --vertices 10:50");
  ASSERT_EQ(shard.exit_code, 0) << shard.output;
  EXPECT_TRUE(contains(shard.output, "shard 10:50 of 1839")) << shard.output;
  EXPECT_FALSE(contains(shard.output, "from the cache")) << "a shard is its own entry\n" << shard.output;
  for (const char* s : {"reconstruction (1024 sampled vertices)", "visibility: texels 16", "section vis-coefficients"})
    EXPECT_TRUE(contains(r1.output, s)) << s << "\n" << r1.output;
}

// A farm's workflow: two shards baked separately, then the merge, which traces nothing.
TEST(BakeTool, ShardsMergeWithoutTracing) {
  const std::string dir = bake_dir("shards");
  const std::string args = " --scene " + std::string(SGB_SCENES_DIR) + "/bunny.json --resolution 4 --terms 4 --device embree --cache " +
                           dir + "/cache";
  for (const char* range : {" --vertices 0:1000", " --vertices 1000:1839"}) {
    ToolRun r = run(kBake + args + range);
    ASSERT_EQ(r.exit_code, 0) << r.output;
    EXPECT_TRUE(contains(r.output, ".sgbshard")) << r.output;
  }
  ToolRun merged = run(kBake + args);
  ASSERT_EQ(merged.exit_code, 0) << merged.output;
  EXPECT_TRUE(contains(merged.output, "1839 vertices read from 2 shards")) << merged.output;
  EXPECT_TRUE(contains(merged.output, "(0 rays")) << merged.output;
}

// render --bake on bakes into the cache that `bake` reads, and reads it the next time.
TEST(BakeTool, RenderBakesIntoTheSharedCacheWhenItLacksTheBake) {
  const std::string dir = bake_dir("render");
  const std::string out = dir + "/bunny.exr";
  const std::string render = kRender + " --scene " + std::string(SGB_SCENES_DIR) +
                             "/bunny.json --width 32 --height 24 --bake on --bake-resolution 4 --bake-terms 4 --lobes 8 --env-cache " +
                             dir + "/env --bake-cache " + dir + "/cache --out " + out;
  ToolRun first = run(render);
  ASSERT_EQ(first.exit_code, 0) << first.output;
  EXPECT_TRUE(contains(first.output, "bake: baked and stored " + dir + "/cache/")) << first.output;
  ToolRun second = run(render);
  ASSERT_EQ(second.exit_code, 0) << second.output;
  EXPECT_TRUE(contains(second.output, "bake: read " + dir + "/cache/")) << second.output;
  bool recorded = false;
  for (const ImageAttribute& a : read_exr(out).metadata)
    if (a.name == "sgbounce:bake") recorded = contains(a.s, dir + "/cache/");
  EXPECT_TRUE(recorded) << "the EXR names the bake it used";
  ToolRun tool = run(kBake + " --scene " + std::string(SGB_SCENES_DIR) + "/bunny.json --resolution 4 --terms 4 --device embree --cache " +
                     dir + "/cache");
  ASSERT_EQ(tool.exit_code, 0) << tool.output;
  EXPECT_TRUE(contains(tool.output, "from the cache")) << tool.output;
  // Bad bake settings stop the render before it writes anything.
  fs::remove(out);
  ToolRun bad = run(kRender + " --scene " + std::string(SGB_SCENES_DIR) +
                    "/bunny.json --width 32 --height 24 --bake on --bake-resolution 4 --bake-terms 17 --bake-cache " + dir +
                    "/cache --out " + out);
  EXPECT_EQ(bad.exit_code, 2) << bad.output;
  EXPECT_TRUE(contains(bad.output, "terms 17")) << bad.output;
  EXPECT_FALSE(fs::exists(out));
}

// --device auto takes Embree when the only Vulkan device is a CPU and says so; --device cpu still
// runs the compute bake there.
TEST(BakeTool, AutoDeviceExplainsWhichBakeTracesTheMaps) {
  const std::string dir = bake_dir("auto");
  const std::string args = " --scene " + std::string(SGB_SCENES_DIR) + "/bunny.json --resolution 4 --terms 4 --cache " + dir;
  ToolRun automatic = run(kBake + args + "/auto");
  ASSERT_EQ(automatic.exit_code, 0) << automatic.output;
  if (contains(automatic.output, "llvmpipe"))
    EXPECT_TRUE(contains(automatic.output, "maps from the Embree CPU bake (--device auto found only llvmpipe")) << automatic.output;
  else
    EXPECT_TRUE(contains(automatic.output, "maps from the compute bake on")) << automatic.output;
  ToolRun cpu = run(kBake + args + "/cpu --device cpu");
  ASSERT_EQ(cpu.exit_code, 0) << cpu.output;
  EXPECT_TRUE(contains(cpu.output, "maps from the compute bake on llvmpipe")) << cpu.output;
}

TEST(BakeTool, MaxErrorChoosesTheTerms) {
  const std::string dir = bake_dir("max_error");
  ToolRun r = run(kBake + " --scene " + std::string(SGB_SCENES_DIR) + "/bunny.json --resolution 4 --max-error 0.5 --device embree --cache " +
                  dir + "/cache");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(contains(r.output, "residual ratio 0.")) << r.output;
}

// bench_bake --whole, issue 5's benchmark: both whole bakes, each in its own process, their stages,
// memory and ratios (the numbers themselves belong to the benchmark, not to a test).
TEST(BenchBakeTool, WholeRunsBothBakesAndReportsTheirStagesAndRatio) {
  const std::string bench = SGB_BENCH_BAKE_EXE;
  ToolRun r = run(bench + " --whole --scene " + std::string(SGB_SCENES_DIR) + "/bunny.json --resolution 8");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  for (const char* s : {"8x8 maps, N_D 48, 8x8 visibility", "1 pair(s)", "maps s", "host MiB", "device MiB",
                        "pair 1: compute / Embree", "with the PCA evened (compute first"})
    EXPECT_TRUE(contains(r.output, s)) << s << "\n" << r.output;
  EXPECT_TRUE(contains(r.output, "  1     compute ")) << r.output;
  EXPECT_TRUE(contains(r.output, "  1     Embree ")) << r.output;
  // The child's bad input reaches the parent as an input error (exit code 2), naming the file.
  ToolRun bad = run(bench + " --whole --scene " + bake_dir("bench") + "/no_such.json --resolution 8");
  EXPECT_EQ(bad.exit_code, 2) << bad.output;
  EXPECT_TRUE(contains(bad.output, "no_such.json")) << bad.output;
}

TEST(BakeTool, BadInputExitsWith2AndWritesNothing) {
  const std::string dir = bake_dir("bad");
  const std::string scene = " --scene " + std::string(SGB_SCENES_DIR) + "/bunny.json";
  const std::string tail = " --device embree --cache " + dir + "/cache --out " + dir + "/never.sgbbake";
  struct Case {
    std::string args, expected;
  };
  const std::vector<Case> cases = {
      {" --resolution 4" + tail, "--scene"},
      {" --scene " + dir + "/no_such.json --resolution 4" + tail, dir + "/no_such.json"},
      {scene + " --resolution 0" + tail, "--resolution"},
      {scene + " --resolution 4 --terms 4 --max-error 0.1" + tail, "excludes"},
      {scene + " --resolution 4 --terms 17" + tail, "terms 17"},
      {scene + " --resolution 4 --vertices 5" + tail, "--vertices '5'"},
      {scene + " --resolution 4 --vertices 10:5" + tail, "--vertices '10:5'"},
      {scene + " --resolution 4 --vertices 0:99999" + tail, "99999"},
      {scene + " --resolution 4 --no-such-flag" + tail, "--no-such-flag"},
      {scene + " --resolution 4 --visibility-resolution 3" + tail, "visibility resolution 3 does not divide"},
      {scene + " --resolution 4 --terms 4 --vertices 0:10" + tail, "--out with --vertices"},
      {scene + " --resolution 4 --terms 4 --pca device" + tail, "--pca device needs a Vulkan device"},
      {scene + " --resolution 4 --terms 4 --ssdf device" + tail, "--ssdf device needs a Vulkan device"},
      {scene + " --resolution 4 --terms 4 --ssdf gpu" + tail, "--ssdf"},
  };
  for (const Case& c : cases) {
    ToolRun r = run(kBake + c.args);
    EXPECT_EQ(r.exit_code, 2) << c.args << "\n" << r.output;
    EXPECT_TRUE(contains(r.output, c.expected)) << "expected \"" << c.expected << "\" for" << c.args << "\n" << r.output;
  }
  EXPECT_TRUE(file_names(dir + "/cache").empty()) << "nothing was baked, so nothing was cached";
  EXPECT_TRUE(file_names(dir).empty() || file_names(dir) == std::vector<std::string>{"cache"});
}

}  // namespace
}  // namespace sgb

namespace sgb {
namespace {

// render --mode direct: SG direct light with the bake's shadows, the direct pass's layers and
// header; --bake off renders unshadowed; bad direct settings stop before any output.
TEST(RenderTool, DirectModeShadesWithTheBakeAndWritesItsLayers) {
  const std::string dir = bake_dir("direct");
  const std::string base = kRender + " --scene " + std::string(SGB_SCENES_DIR) +
                           "/bunny.json --mode direct --width 32 --height 32 --bake-resolution 8 --bake-terms 4 --lobes 8 --env-cache " +
                           dir + "/env --bake-cache " + dir + "/cache";
  const std::string out = dir + "/direct.exr";
  ToolRun r = run(base + " --out " + out);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(contains(r.output, "direct: 8 lobes")) << r.output;
  EXPECT_TRUE(contains(r.output, "shadows from the bake")) << r.output;
  ExrContents exr = read_exr(out);
  for (const char* name : {"diffuse.R", "specLobe.sharpness", "specColor.amplitude", "albedo.R"})
    EXPECT_NE(std::find(exr.channel_names.begin(), exr.channel_names.end(), name), exr.channel_names.end()) << name;
  std::map<std::string, std::string> meta;
  for (const ImageAttribute& a : exr.metadata) meta[a.name] = a.type == ImageAttribute::Type::String ? a.s : std::to_string(a.i);
  EXPECT_EQ(meta["sgbounce:mode"], "direct");
  EXPECT_EQ(meta["sgbounce:shadows"], "1");
  EXPECT_EQ(meta["sgbounce:specular"], "0") << "the bunny is rough: no SG specular work";
  // The bunny is lit: the image centre (on the bunny) has radiance.
  EXPECT_GT(exr.image.at(16, 16, 0), 0.0f);

  const std::string unshadowed = dir + "/unshadowed.exr";
  ToolRun off = run(base + " --bake off --out " + unshadowed);
  ASSERT_EQ(off.exit_code, 0) << off.output;
  EXPECT_TRUE(contains(off.output, "shadows off")) << off.output;
  ExrContents lit = read_exr(unshadowed);
  double sum_shadowed = 0.0, sum_lit = 0.0;
  for (uint32_t y = 0; y < 32; ++y)
    for (uint32_t x = 0; x < 32; ++x) {
      sum_shadowed += exr.image.at(x, y, 1);
      sum_lit += lit.image.at(x, y, 1);
    }
  EXPECT_GT(sum_lit, sum_shadowed) << "unshadowed light must be brighter (the bunny shadows itself)";

  const std::string never = dir + "/never.exr";
  for (const char* bad : {" --lobes 0", " --cosine exact", " --mode indirect-soon", " --specular maybe"}) {
    ToolRun b = run(base + bad + " --out " + never);
    EXPECT_EQ(b.exit_code, 2) << bad << "\n" << b.output;
    EXPECT_FALSE(fs::exists(never)) << bad;
  }
}

// render --mode combined (the default): direct + indirect, with the indirect pass's layers; R G B
// is their sum. Uniform hemisphere sampling estimates the same image; --mode indirect cannot run
// without the bake.
TEST(RenderTool, CombinedModeAddsTheIndirectLayers) {
  const std::string dir = bake_dir("combined");
  const std::string base = kRender + " --scene " + std::string(SGB_SCENES_DIR) +
                           "/bunny.json --width 24 --height 24 --bake-resolution 8 --bake-terms 4 --lobes 8 "
                           "--env-cache " + dir + "/env --bake-cache " + dir + "/cache";
  const std::string out = dir + "/combined.exr";
  ToolRun r = run(base + " --samples 4 --out " + out);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(contains(r.output, "indirect: 4 samples per pixel")) << r.output;
  ExrContents exr = read_exr(out);
  std::map<std::string, std::string> meta;
  for (const ImageAttribute& a : exr.metadata) meta[a.name] = a.type == ImageAttribute::Type::String ? a.s : std::to_string(a.i);
  EXPECT_EQ(meta["sgbounce:mode"], "combined") << "combined is the default mode";
  const auto channel = [&](const char* name) {
    const auto it = std::find(exr.channel_names.begin(), exr.channel_names.end(), name);
    EXPECT_NE(it, exr.channel_names.end()) << name;
    return uint32_t(it - exr.channel_names.begin());
  };
  const uint32_t d = channel("direct.G"), i = channel("indirect.G"), f = channel("fallback");
  for (uint32_t y = 0; y < 24; ++y)
    for (uint32_t x = 0; x < 24; ++x) {
      EXPECT_NEAR(exr.image.at(x, y, 1), exr.image.at(x, y, d) + exr.image.at(x, y, i), 1e-5f) << x << "," << y;
      EXPECT_GE(exr.image.at(x, y, f), 0.0f);
      EXPECT_LE(exr.image.at(x, y, f), 1.0f);
    }
  // Uniform sampling: the same indirect light on average (64 samples, the image's mean), noisier.
  const std::string cos_out = dir + "/cos.exr", uni_out = dir + "/uniform.exr";
  // (One sample per pixel: antialiasing's sub-samples, with N_s / S samples each, would make the
  // 24x24 image's mean noisier than the check's 10%; the hemisphere is what is compared here.)
  ToolRun c = run(base + " --mode indirect --aa off --samples 64 --out " + cos_out);
  ToolRun u = run(base + " --mode indirect --aa off --samples 64 --hemisphere uniform --out " + uni_out);
  ASSERT_EQ(c.exit_code, 0) << c.output;
  ASSERT_EQ(u.exit_code, 0) << u.output;
  ExrContents ce = read_exr(cos_out), ue = read_exr(uni_out);
  double sum_cos = 0.0, sum_uni = 0.0;
  for (uint32_t y = 0; y < 24; ++y)
    for (uint32_t x = 0; x < 24; ++x) {
      sum_cos += ce.image.at(x, y, 1);
      sum_uni += ue.image.at(x, y, 1);
    }
  EXPECT_GT(sum_cos, 0.0);
  EXPECT_NEAR(sum_uni / sum_cos, 1.0, 0.1) << "uniform and cosine sampling estimate the same indirect light";
  const std::string never = dir + "/never.exr";
  ToolRun bad_h = run(base + " --hemisphere sphere --out " + never);
  EXPECT_EQ(bad_h.exit_code, 2) << bad_h.output;
  ToolRun bad = run(base + " --mode indirect --bake off --out " + never);
  EXPECT_EQ(bad.exit_code, 2) << bad.output;
  EXPECT_TRUE(contains(bad.output, "--bake off")) << bad.output;
  EXPECT_FALSE(fs::exists(never));
}

// --environment replaces the manifest's map (the settings header names it); a missing one is a
// clear error that writes nothing.
TEST(RenderTool, EnvironmentFlagReplacesTheManifestsMap) {
  const std::string out = out_dir() + "/paper_overcast.exr";
  fs::remove(out);
  const std::string base = kRender + " --scene " + std::string(SGB_SCENES_DIR) + "/paper.json --mode gbuffer --width 16 --height 12";
  ToolRun r = run(base + " --environment " + std::string(SGB_SCENES_DIR) + "/kloofendal_overcast_1k.hdr --out " + out);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(contains(r.output, "kloofendal_overcast_1k.hdr")) << r.output;
  std::string settings;
  for (const ImageAttribute& a : read_exr(out).metadata)
    if (a.name == "sgbounce:settings") settings = a.s;
  EXPECT_TRUE(contains(nlohmann::json::parse(settings)["environment"].get<std::string>(), "kloofendal_overcast_1k.hdr"));
  const std::string never = out_dir() + "/never_env.exr";
  fs::remove(never);
  ToolRun bad = run(base + " --environment /no/such/map.hdr --out " + never);
  EXPECT_EQ(bad.exit_code, 2) << bad.output;
  EXPECT_TRUE(contains(bad.output, "/no/such/map.hdr")) << bad.output;
  EXPECT_FALSE(fs::exists(never));
}

// ---------------------------------------------------------------------------------------------
// Sequences (issue 8): render --frames.

std::map<std::string, std::string> metadata_of(const ExrContents& exr) {
  std::map<std::string, std::string> meta;
  for (const ImageAttribute& a : exr.metadata)
    meta[a.name] = a.type == ImageAttribute::Type::String ? a.s
                   : a.type == ImageAttribute::Type::Int  ? std::to_string(a.i)
                                                          : fmt::format("{:.6g}", a.f);
  return meta;
}

std::vector<std::string> temporaries_in(const std::string& dir) {
  std::vector<std::string> found;
  for (const auto& e : fs::directory_iterator(dir))
    if (contains(e.path().filename().string(), ".tmp-")) found.push_back(e.path().string());
  return found;
}

// The bunny with a tiny bake, so that a sequence takes seconds; the environment turns at 90 deg/s.
std::string sequence_command(const std::string& dir, const std::string& size) {
  return kRender + " --scene " + std::string(SGB_SCENES_DIR) + "/bunny.json --width " + size + " --height " + size +
         " --bake-resolution 8 --bake-terms 4 --lobes 8 --env-cache " + dir + "/env --bake-cache " + dir +
         "/cache --env-spin 90";
}

// Each frame: its own EXR under the '#' pattern, with every layer, its frame number, time and
// environment rotation in the header, one bake for all; the frames differ as the light turns.
TEST(RenderTool, SequenceWritesEachFrameWithItsLayersAndMetadata) {
  const std::string dir = bake_dir("sequence");
  ToolRun r = run(sequence_command(dir, "16") + " --samples 4 --frames 3-6 --preview png --out " + dir + "/seq_###.exr");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(contains(r.output, "4 frame(s) written, 0 skipped")) << r.output;
  EXPECT_TRUE(contains(r.output, "environment turning at 90 deg/s")) << r.output;
  ASSERT_EQ(std::distance(fs::directory_iterator(dir + "/cache"), fs::directory_iterator()), 1) << "one bake";
  std::vector<ImageF> images;
  for (int f = 3; f <= 6; ++f) {
    SCOPED_TRACE(f);
    const std::string path = fmt::format("{}/seq_{:03d}.exr", dir, f);
    ExrContents exr = read_exr(path);
    for (const char* layer : {"R", "direct.R", "indirect.R", "fallback", "P.X", "N.X", "albedo.R", "diffuse.R"})
      EXPECT_NE(std::find(exr.channel_names.begin(), exr.channel_names.end(), layer), exr.channel_names.end()) << layer;
    std::map<std::string, std::string> meta = metadata_of(exr);
    EXPECT_EQ(meta["sgbounce:frame"], std::to_string(f));
    EXPECT_NEAR(std::stod(meta["sgbounce:time"]), (f - 1) / 24.0, 1e-6);
    EXPECT_EQ(meta["sgbounce:frameRange"], "3-6");
    EXPECT_FALSE(meta["sgbounce:bakeId"].empty());
    EXPECT_FALSE(meta["sgbounce:version"].empty());
    EXPECT_TRUE(meta.count("render:passMs:indirect-gather")) << "per-pass times";
    const nlohmann::json settings = nlohmann::json::parse(meta["sgbounce:settings"]);
    EXPECT_NEAR(settings["env_rotation_deg"].get<double>(), 90.0 * (f - 1) / 24.0, 1e-4);
    EXPECT_EQ(settings["samples"], 4);
    EXPECT_EQ(png_size(fmt::format("{}/seq_{:03d}.png", dir, f)), (std::pair<uint32_t, uint32_t>(16, 16)));
    images.push_back(std::move(exr.image));
  }
  double change = 0.0;
  for (size_t i = 0; i < images[0].texels.size(); ++i) change += std::abs(images[3].texels[i] - images[0].texels[i]);
  EXPECT_GT(change, 0.0) << "the environment turned between frames 3 and 6";
  EXPECT_TRUE(temporaries_in(dir).empty());
}

// Killed midway (SIGKILL: no chance to clean up) and rerun with --skip-existing, the sequence
// finishes: the frames already written are kept as they are, a damaged file and a dead
// process's temporary file are replaced, and every frame loads.
TEST(RenderTool, KilledSequenceResumesWithSkipExisting) {
  const std::string dir = bake_dir("resume");
  const std::string pattern = dir + "/f_####.exr";
  const std::string command = sequence_command(dir, "96") + " --samples 64 --frames 1-24 --out " + pattern;
  // Waits (at most 120 s) for frame 3's file, then kills the render.
  const std::string killer = "sh -c '" + command + " > " + dir + "/first.log 2>&1 & pid=$!; i=0; while [ ! -e " + dir +
                             "/f_0003.exr ] && [ $i -lt 6000 ]; do sleep 0.02; i=$((i+1)); done; kill -9 $pid; wait $pid'";
  run(killer);
  std::vector<int> kept;
  std::map<int, fs::file_time_type> times;
  for (int f = 1; f <= 24; ++f)
    if (fs::exists(fmt::format("{}/f_{:04d}.exr", dir, f))) {
      kept.push_back(f);
      times[f] = fs::last_write_time(fmt::format("{}/f_{:04d}.exr", dir, f));
    }
  ASSERT_GE(kept.size(), 3u) << "frames 1-3 were written before the kill";
  ASSERT_LT(kept.size(), 23u) << "the kill came too late to test resuming; the frames are too fast";
  // What a crash can leave: a damaged frame file and a temporary file of a process that is gone.
  std::ofstream(dir + "/f_0024.exr") << "not an EXR";
  std::ofstream(dir + "/f_0023.exr.tmp-999999999-0") << "half a frame";

  ToolRun r = run(command + " --skip-existing");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(contains(r.output, fmt::format("skipping {} frame(s) already written", kept.size()))) << r.output;
  EXPECT_TRUE(contains(r.output, "f_0024.exr exists but it does not read back")) << r.output;
  EXPECT_TRUE(contains(r.output, "removed 1 temporary file(s)")) << r.output;
  for (int f = 1; f <= 24; ++f) {
    SCOPED_TRACE(f);
    const std::string path = fmt::format("{}/f_{:04d}.exr", dir, f);
    ExrContents exr = read_exr(path);
    EXPECT_EQ(metadata_of(exr)["sgbounce:frame"], std::to_string(f));
    EXPECT_EQ(exr.image.width, 96u);
    if (times.count(f)) {
      EXPECT_EQ(fs::last_write_time(path), times[f]) << "a frame written whole was rendered again";
    }
  }
  EXPECT_TRUE(temporaries_in(dir).empty());
  ToolRun again = run(command + " --skip-existing");
  ASSERT_EQ(again.exit_code, 0) << again.output;
  EXPECT_TRUE(contains(again.output, "all 24 frames of 1-24 are already written")) << again.output;
}

// SIGTERM (or Ctrl-C) stops the sequence after the frame being rendered: exit 130, a message
// saying how to resume, and every file on disk whole.
TEST(RenderTool, TerminatedSequenceStopsAfterTheFrameAndSaysHowToResume) {
  const std::string dir = bake_dir("terminate");
  const std::string command = sequence_command(dir, "96") + " --samples 64 --frames 1-24 --out " + dir + "/t_##.exr";
  const std::string stopper = "sh -c '" + command + " > " + dir + "/log 2>&1 & pid=$!; i=0; while [ ! -e " + dir +
                              "/t_02.exr ] && [ $i -lt 6000 ]; do sleep 0.02; i=$((i+1)); done; kill -TERM $pid; wait $pid; "
                              "echo exit=$?'";
  ToolRun r = run(stopper);
  std::ifstream log_file(dir + "/log");
  const std::string log((std::istreambuf_iterator<char>(log_file)), std::istreambuf_iterator<char>());
  EXPECT_TRUE(contains(r.output, "exit=130")) << r.output << log;
  EXPECT_TRUE(contains(log, "rerun with --skip-existing to finish them")) << log;
  uint32_t present = 0;
  for (int f = 1; f <= 24; ++f) {
    const std::string path = fmt::format("{}/t_{:02d}.exr", dir, f);
    if (!fs::exists(path)) continue;
    ++present;
    EXPECT_EQ(metadata_of(read_exr(path))["sgbounce:frame"], std::to_string(f));
  }
  EXPECT_GE(present, 2u);
  EXPECT_LT(present, 24u) << "stopped before the end";
  EXPECT_TRUE(temporaries_in(dir).empty());
}

// The camera follows the glTF file's animation of its camera node (scenes/paper_dolly.glb: 2 s);
// the G-buffer alone, so that no bake is needed.
TEST(RenderTool, SequenceCameraFollowsTheGltfAnimation) {
  const std::string dir = bake_dir("dolly");
  ToolRun r = run(kRender + " --scene " + std::string(SGB_SCENES_DIR) + "/paper_dolly.json --mode gbuffer --width 16 "
                  "--height 12 --frames 1-49 --out " + dir + "/d_##.exr");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(contains(r.output, "camera from the glTF animation 'dolly' (0-2 s)")) << r.output;
  const auto eye = [&](int f) {
    const ExrContents exr = read_exr(fmt::format("{}/d_{:02d}.exr", dir, f));
    const nlohmann::json s = nlohmann::json::parse(metadata_of(exr)["sgbounce:settings"]);
    return std::array<double, 3>{s["eye"][0].get<double>(), s["eye"][1].get<double>(), s["eye"][2].get<double>()};
  };
  const std::array<double, 3> first = eye(1), middle = eye(25), last = eye(49);
  // Frame 1 is the still camera of paper_scene.glb; the dolly turns it about a vertical axis, so the
  // height stays and the camera moves.
  EXPECT_NEAR(first[0], 1.6, 1e-3);
  EXPECT_NEAR(first[1], 1.1, 1e-3);
  EXPECT_NEAR(first[2], 2.2, 1e-3);
  EXPECT_NEAR(last[1], 1.1, 1e-3);
  EXPECT_GT(std::hypot(last[0] - first[0], last[2] - first[2]), 0.1);
  EXPECT_GT(std::hypot(middle[0] - first[0], middle[2] - first[2]), 0.01);
  EXPECT_LT(std::hypot(middle[0] - first[0], middle[2] - first[2]), std::hypot(last[0] - first[0], last[2] - first[2]));
}

TEST(RenderTool, BadSequenceFlagsExitWith2AndWriteNothing) {
  const std::string dir = bake_dir("bad_sequence");
  const std::string base = sequence_command(dir, "8") + " --out " + dir + "/b_##.exr";
  for (const char* bad : {" --frames 5-2", " --frames x", " --frames -3", " --skip-existing",
                          " --frames 1-2 --camera-motion gltf", " --frames 1-2 --preview gif", " --frames 1-2 --fps 0"}) {
    SCOPED_TRACE(bad);
    ToolRun r = run(base + bad);
    EXPECT_EQ(r.exit_code, 2) << r.output;
  }
  EXPECT_TRUE(fs::is_empty(dir)) << "nothing written, not even a cache";
}

// time --env-spin: the environment turns from frame to frame, so vertex-visibility (once per
// rotation) runs in every timed frame; without it, only in the warm-up.
TEST(TimeTool, EnvSpinTimesThePerRotationPassesInEveryFrame) {
  const std::string dir = bake_dir("time_spin");
  const std::string base = kTime + " --scene " + std::string(SGB_SCENES_DIR) +
                           "/bunny.json --width 16 --height 16 --bake-resolution 8 --bake-terms 4 --lobes 8 --samples 4 "
                           "--frames 3 --warmup 1 --env-cache " + dir + "/env --bake-cache " + dir + "/cache";
  const auto vertex_visibility_frames = [&](const std::string& extra) {
    ToolRun r = run(base + extra + " --json " + dir + "/t.json");
    EXPECT_EQ(r.exit_code, 0) << r.output;
    const nlohmann::json j = nlohmann::json::parse(std::ifstream(dir + "/t.json"));
    for (const auto& p : j["passes"])
      if (p["name"] == "vertex-visibility") return p["runs"].get<int>();
    return 0;
  };
  EXPECT_EQ(vertex_visibility_frames(""), 0) << "a still environment: vertex-visibility only in the warm-up";
  EXPECT_EQ(vertex_visibility_frames(" --env-spin 90"), 3) << "a turning one: in every timed frame";
  ToolRun r = run(base + " --env-spin 90");
  EXPECT_TRUE(contains(r.output, "environment turning at 90 deg/s at 24 fps")) << r.output;
}

// The sun-shadow pass runs only when lobes are traced: under the park's sun with --sun-shadows
// traced, not with baked.
TEST(TimeTool, SunShadowPassRunsOnlyForTracedLobes) {
  const std::string dir = bake_dir("time_sun");
  const std::string base = kTime + " --scene " + std::string(SGB_SCENES_DIR) + "/bunny.json --environment " +
                           std::string(SGB_SCENES_DIR) +
                           "/rooitou_park_1k.hdr --width 16 --height 16 --bake-resolution 8 --bake-terms 4 --samples 4 "
                           "--frames 2 --warmup 1 --validation --env-cache " + dir + "/env --bake-cache " + dir + "/cache";
  ToolRun traced = run(base + " --sun-shadows traced");
  ToolRun baked = run(base + " --sun-shadows baked");
  ASSERT_EQ(traced.exit_code, 0) << traced.output;
  ASSERT_EQ(baked.exit_code, 0) << baked.output;
  EXPECT_TRUE(contains(traced.output, "\nsun-shadow ")) << traced.output;
  EXPECT_FALSE(contains(baked.output, "\nsun-shadow ")) << baked.output;
  EXPECT_TRUE(contains(baked.output, "\nsg-direct ")) << baked.output;
}

// time --json then --compare: per-pass ratios of two runs, and clear errors for files that are not
// timing files.
TEST(TimeTool, CompareReadsTwoRunsAndPrintsRatios) {
  const std::string a = out_dir() + "/time_a.json", b = out_dir() + "/time_b.json";
  const std::string base = kTime + " --scene " + std::string(SGB_SCENES_DIR) + "/paper.json --mode gbuffer --frames 4 --warmup 1";
  ToolRun ra = run(base + " --width 32 --height 24 --json " + a);
  ToolRun rb = run(base + " --width 64 --height 48 --json " + b);
  ASSERT_EQ(ra.exit_code, 0) << ra.output;
  ASSERT_EQ(rb.exit_code, 0) << rb.output;
  EXPECT_TRUE(contains(ra.output, "gpu p95")) << ra.output;
  std::ifstream fa(a);
  const nlohmann::json ja = nlohmann::json::parse(fa);
  for (const auto& p : ja["passes"]) {
    EXPECT_LE(p["gpu_ms"]["median"].get<double>(), p["gpu_ms"]["p95"].get<double>()) << p.dump();
    EXPECT_LE(p["gpu_ms"]["p95"].get<double>(), p["gpu_ms"]["max"].get<double>()) << p.dump();
  }
  EXPECT_GT(ja["peak_host_resident_bytes"].get<double>(), 0.0);
  ToolRun c = run(kTime + " --compare " + a + " " + b);
  ASSERT_EQ(c.exit_code, 0) << c.output;
  EXPECT_TRUE(contains(c.output, "B/A")) << c.output;
  EXPECT_TRUE(contains(c.output, "gbuffer")) << c.output;
  EXPECT_TRUE(contains(c.output, "note: width differs")) << c.output;
  // The frame line's ratio is B's median over A's, as printed in the table.
  const nlohmann::json jb = nlohmann::json::parse(std::ifstream(b));
  const double ratio = jb["frame_gpu_ms"]["median"].get<double>() / ja["frame_gpu_ms"]["median"].get<double>();
  EXPECT_TRUE(contains(c.output, fmt::format("B takes {:.3f}x", ratio))) << c.output;
  const std::string not_timing = out_dir() + "/not_timing.json";
  std::ofstream(not_timing) << R"({"passes": []})";
  for (const std::string& args : {" --compare " + a + " /no/such.json", " --compare " + a + " " + not_timing, " --compare " + a}) {
    SCOPED_TRACE(args);
    ToolRun bad = run(kTime + args);
    EXPECT_EQ(bad.exit_code, 2) << bad.output;
  }
}

}  // namespace
}  // namespace sgb
