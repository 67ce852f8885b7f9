// The bake service (bake/bake_service.h) end to end on the bunny at 8x8 maps and N_D = 8 with the
// Embree bake (no GPU): the file reads back and reconstructs the maps with the residual its
// eigenvalues predict; the cache answers a second time with the same data, re-bakes after a
// truncation or a flipped bit (with a warning), misses for another resolution or a moved vertex,
// and a bake killed midway leaves nothing that loads.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fmt/format.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <thread>

#include "bake/bake_service.h"
#include "bake/cpu_bake.h"
#include "core/error.h"
#include "core/log.h"
#include "scene/embree_scene.h"
#include "shared/hemisphere.h"

using namespace sgb;
namespace fs = std::filesystem;

namespace {

const Scene& bunny() {
  static const Scene scene = load_gltf(std::string(SGB_SCENES_DIR) + "/bunny_low.glb");
  return scene;
}

bake::BakeSettings small_settings() {
  bake::BakeSettings st;
  st.maps.resolution = 8;
  st.maps.threads = 2;
  st.terms = 8;
  st.use_device = false;
  st.batch_vertices = 256;
  return st;
}

// Collects warnings for the scope's lifetime.
class WarningCapture {
 public:
  WarningCapture() {
    previous_ = set_log_sink([this](LogLevel level, std::string_view m) {
      if (level == LogLevel::Warning) warnings.emplace_back(m);
    });
  }
  ~WarningCapture() { set_log_sink(previous_); }
  std::vector<std::string> warnings;

 private:
  LogSink previous_;
};

class BakeServiceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = fs::temp_directory_path() / fmt::format("sgb-bake-service-test-{}-{}", ::getpid(), info->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string cache_dir() const { return (dir_ / "cache").string(); }
  fs::path dir_;
};

std::vector<std::string> file_names(const std::string& dir) {
  std::vector<std::string> names;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec)) names.push_back(e.path().filename().string());
  return names;
}

void expect_same_bake(const bake::BakeOutputs& a, const bake::BakeOutputs& b) {
  EXPECT_EQ(a.geometry_hash, b.geometry_hash);
  EXPECT_EQ(std::memcmp(&a.parameters, &b.parameters, sizeof(a.parameters)), 0);
  EXPECT_EQ(a.vertices, b.vertices);
  EXPECT_EQ(a.texels, b.texels);
  EXPECT_EQ(a.terms, b.terms);
  EXPECT_EQ(a.mean, b.mean);
  EXPECT_EQ(a.eigenvectors, b.eigenvectors);
  EXPECT_EQ(a.eigenvalues, b.eigenvalues);
  EXPECT_EQ(a.coefficients, b.coefficients);
  EXPECT_EQ(a.visibility.terms, b.visibility.terms);
  EXPECT_EQ(a.visibility.mean, b.visibility.mean);
  EXPECT_EQ(a.visibility.eigenvectors, b.visibility.eigenvectors);
  EXPECT_EQ(a.visibility.coefficients, b.visibility.coefficients);
  EXPECT_EQ(a.statistics.sampled_vertices, b.statistics.sampled_vertices);
  EXPECT_FLOAT_EQ(float(a.statistics.mean_relative_error), float(b.statistics.mean_relative_error));
}

}  // namespace

TEST_F(BakeServiceTest, EndToEndFileReadsBackAndReconstructsWithThePredictedResidual) {
  const Scene& scene = bunny();
  const bake::BakeSettings st = small_settings();
  std::vector<bake::BakeProgress> seen;
  const bake::BakeOutputs out = bake::run_bake(scene, nullptr, st, [&](const bake::BakeProgress& p) { seen.push_back(p); });
  const uint32_t V = uint32_t(scene.positions.size()), T = 64;
  EXPECT_EQ(out.vertices, V);
  EXPECT_EQ(out.texels, T);
  EXPECT_EQ(out.terms, 8u);
  EXPECT_FALSE(out.device_bake);
  EXPECT_EQ(out.rays, uint64_t(V) * T);
  // float16 maps on the host, plus one float32 batch for staging.
  EXPECT_EQ(out.maps_peak_bytes, uint64_t(V) * T * 2 + uint64_t(std::min(st.batch_vertices, V)) * T * 4);
  EXPECT_TRUE(out.pca_converged);
  EXPECT_GT(out.explained_variance, 0.5);
  EXPECT_NEAR(out.explained_variance + out.residual_ratio, 1.0, 1e-12);
  for (size_t i = 1; i < out.eigenvalues.size(); ++i) EXPECT_GE(out.eigenvalues[i - 1], out.eigenvalues[i]);
  // Progress: every maps batch (8 of 256 vertices for 1,839), ending at the total; PCA passes; coefficients.
  uint32_t map_reports = 0;
  for (const bake::BakeProgress& p : seen) map_reports += p.stage == bake::BakeStage::Maps;
  EXPECT_EQ(map_reports, 1u + (V + 255) / 256);
  ASSERT_FALSE(seen.empty());
  EXPECT_EQ(seen.back().stage, bake::BakeStage::Visibility);

  const bake::BakeParameters& p = out.parameters;
  EXPECT_EQ(p.map_resolution, 8u);
  EXPECT_EQ(p.pca_terms, 8u);
  EXPECT_EQ(p.vertex_begin, 0u);
  EXPECT_EQ(p.vertex_end, V);
  EXPECT_EQ(p.vertex_total, V);
  EXPECT_EQ(p.miss_encoding, SGB_DISTANCE_ENCODING_SCALED_INVERSE);
  EXPECT_EQ(p.hemisphere_mapping, SGB_HEMISPHERE_MAPPING_EQUAL_AREA);
  EXPECT_EQ(p.distance_scale, bake::default_distance_scale(scene));
  EXPECT_EQ(p.cube_face_resolution, 0u);
  EXPECT_EQ(p.parameters_hash, bake::parameters_hash(bake::resolve_settings(scene, st)));

  // The file, read with the bake file's own expectations.
  const std::string path = (dir_ / "bunny.sgbbake").string();
  bake::write_bake(path, out);
  bake::BakeExpectation ex;
  ex.geometry_hash = bake::geometry_hash(scene);
  ex.parameters = p;
  ex.sections = {{"mean", bake::ElementType::F32, 1, T},
                 {"eigenvectors", bake::ElementType::F32, 8, T},
                 {"eigenvalues", bake::ElementType::F32, 1, 8},
                 {"coefficients", bake::ElementType::F32, V, 8}};
  const bake::BakeFile file = bake::read_bake_file(path, ex);
  EXPECT_EQ(bake::section_floats(file.section("coefficients")), out.coefficients);
  const bake::BakeOutputs back = bake::read_bake(path, scene, st);
  expect_same_bake(out, back);
  EXPECT_TRUE(back.from_cache);
  EXPECT_NEAR(back.explained_variance, out.explained_variance, 1e-6);

  // Reconstruct every map from the file and compare with the maps baked again here: the mean
  // squared residual per vertex is the variance the eigenvalues leave, total - sum of eigenvalues.
  const EmbreeScene embree(scene.positions, scene.triangles);
  const bake::BakeSettings resolved = bake::resolve_settings(scene, st);
  std::vector<float> maps(size_t(V) * T);
  bake::bake_maps_embree(scene, embree, resolved.maps, 0, V, maps);
  double residual = 0.0, total = 0.0;
  for (uint32_t v = 0; v < V; ++v)
    for (uint32_t t = 0; t < T; ++t) {
      double x = back.mean[t];
      for (uint32_t j = 0; j < 8; ++j) x += double(back.coefficients[v * 8 + j]) * back.eigenvectors[j * T + t];
      const double m = maps[size_t(v) * T + t];
      residual += (m - x) * (m - x);
      total += (m - back.mean[t]) * (m - back.mean[t]);
    }
  residual /= V;
  total /= V;
  double kept = 0.0;
  for (float e : back.eigenvalues) kept += e;
  EXPECT_NEAR(total, back.total_variance, 1e-5 * total);
  EXPECT_NEAR(residual, back.total_variance - kept, 1e-3 * back.total_variance)
      << "reconstruction residual " << residual << " against the eigenvalues' " << back.total_variance - kept;
  EXPECT_NEAR(residual / total, out.residual_ratio, 1e-3);
}

TEST_F(BakeServiceTest, SecondLoadOrBakeIsACacheHitWithIdenticalData) {
  const bake::BakeCache cache(cache_dir());
  bool hit = true;
  const bake::BakeOutputs first = bake::load_or_bake(cache, bunny(), nullptr, small_settings(), {}, &hit);
  EXPECT_FALSE(hit);
  EXPECT_FALSE(first.from_cache);
  const bake::BakeOutputs second = bake::load_or_bake(cache, bunny(), nullptr, small_settings(), {}, &hit);
  EXPECT_TRUE(hit);
  EXPECT_TRUE(second.from_cache);
  expect_same_bake(first, second);
  EXPECT_EQ(file_names(cache_dir()), std::vector<std::string>{fs::path(cache.path_for(bunny(), small_settings())).filename().string()})
      << "one entry, no temporary files";
}

TEST_F(BakeServiceTest, TruncatedOrFlippedCacheFileWarnsAndBakesAgain) {
  const bake::BakeCache cache(cache_dir());
  const bake::BakeSettings st = small_settings();
  const bake::BakeOutputs good = bake::load_or_bake(cache, bunny(), nullptr, st);
  const std::string path = cache.path_for(bunny(), st);
  const uint64_t size = fs::file_size(path);
  for (int damage = 0; damage < 2; ++damage) {
    if (damage == 0) {
      fs::resize_file(path, size / 2);
    } else {
      std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
      f.seekg(std::streamoff(size - 100));
      char c = 0;
      f.read(&c, 1);
      c ^= 0x10;
      f.seekp(std::streamoff(size - 100));
      f.write(&c, 1);
    }
    WarningCapture capture;
    EXPECT_FALSE(cache.load(bunny(), st).has_value()) << (damage ? "flipped bit" : "truncated");
    ASSERT_EQ(capture.warnings.size(), 1u) << (damage ? "flipped bit" : "truncated");
    EXPECT_NE(capture.warnings[0].find(path), std::string::npos) << capture.warnings[0];
    EXPECT_NE(capture.warnings[0].find("baking again"), std::string::npos) << capture.warnings[0];
    bool hit = true;
    const bake::BakeOutputs again = bake::load_or_bake(cache, bunny(), nullptr, st, {}, &hit);
    EXPECT_FALSE(hit);
    expect_same_bake(good, again);
    EXPECT_TRUE(cache.load(bunny(), st).has_value()) << "the re-bake replaced the damaged entry";
    EXPECT_EQ(fs::file_size(path), size);
  }
}

TEST_F(BakeServiceTest, AnotherResolutionOrAMovedVertexMisses) {
  const bake::BakeCache cache(cache_dir());
  const bake::BakeSettings st = small_settings();
  bake::load_or_bake(cache, bunny(), nullptr, st);
  WarningCapture capture;
  bake::BakeSettings other = st;
  other.maps.resolution = 4;
  EXPECT_NE(cache.path_for(bunny(), other), cache.path_for(bunny(), st));
  EXPECT_FALSE(cache.load(bunny(), other).has_value());
  other = st;
  other.terms = 6;
  EXPECT_FALSE(cache.load(bunny(), other).has_value());
  Scene moved = bunny();
  moved.positions[100].x += 1e-4f;
  EXPECT_NE(bake::geometry_hash(moved), bake::geometry_hash(bunny()));
  EXPECT_FALSE(cache.load(moved, st).has_value());
  // Materials do not change the maps: same geometry hash, a hit.
  Scene recoloured = bunny();
  recoloured.materials[0].base_color = glm::vec3(0.1f, 0.9f, 0.2f);
  EXPECT_TRUE(cache.load(recoloured, st).has_value());
  EXPECT_TRUE(capture.warnings.empty()) << "a changed scene or setting is a plain miss: " << capture.warnings[0];
  // The same file under the other key's name (a collision) is caught by the header: a miss.
  fs::copy_file(cache.path_for(bunny(), st), cache.path_for(moved, st));
  EXPECT_FALSE(cache.load(moved, st).has_value());
}

TEST_F(BakeServiceTest, MaxResidualChoosesTheSmallestTermsThatMeetIt) {
  bake::BakeSettings st = small_settings();
  const bake::BakeOutputs all = bake::run_bake(bunny(), nullptr, st);
  // A target between the residuals of 3 and 4 terms.
  double kept = 0.0;
  std::vector<double> residual;
  for (float e : all.eigenvalues) residual.push_back(1.0 - (kept += e) / all.total_variance);
  st.max_residual = 0.5 * (residual[2] + residual[3]);
  const bake::BakeCache cache(cache_dir());
  const bake::BakeOutputs chosen = bake::load_or_bake(cache, bunny(), nullptr, st);
  EXPECT_EQ(chosen.terms, 4u);
  EXPECT_EQ(chosen.parameters.pca_terms, 4u);
  EXPECT_LE(chosen.residual_ratio, st.max_residual);
  EXPECT_EQ(chosen.coefficients.size(), size_t(chosen.vertices) * 4);
  bool hit = false;
  const bake::BakeOutputs again = bake::load_or_bake(cache, bunny(), nullptr, st, {}, &hit);
  EXPECT_TRUE(hit);
  expect_same_bake(chosen, again);
}

TEST_F(BakeServiceTest, ShardRecordsItsRangeAndAPartialRangeIsNoBake) {
  bake::BakeSettings st = small_settings();
  st.vertex_begin = 100;
  st.vertex_end = 400;
  const bake::MapShard shard = bake::run_shard(bunny(), nullptr, st);
  EXPECT_EQ(shard.vertex_count(), 300u);
  EXPECT_EQ(shard.parameters.vertex_begin, 100u);
  EXPECT_EQ(shard.parameters.vertex_end, 400u);
  EXPECT_EQ(shard.parameters.vertex_total, bunny().positions.size());
  EXPECT_EQ(shard.parameters.pca_terms, 0u);
  EXPECT_EQ(shard.maps.size(), 300u * 64u);
  EXPECT_EQ(shard.visibility.size(), 300u * 64u);
  EXPECT_EQ(shard.rays, 300u * 64u);
  // The shard's key ignores the range and N_D, so the same maps serve every bake of these maps.
  bake::BakeSettings other = st;
  other.terms = 4;
  other.vertex_begin = 0;
  EXPECT_EQ(bake::maps_hash(bake::resolve_settings(bunny(), other)), bake::maps_hash(bake::resolve_settings(bunny(), st)));
  other.visibility_resolution = 4;
  EXPECT_NE(bake::maps_hash(bake::resolve_settings(bunny(), other)), bake::maps_hash(bake::resolve_settings(bunny(), st)));
  try {
    bake::run_bake(bunny(), nullptr, st);
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("is a shard"), std::string::npos) << e.what();
  }
}

// Two overlapping shards in the cache, then a bake: it traces nothing, reads both and gives the
// bake that tracing everything gives, bit for bit. A corrupt shard is warned about and traced again.
TEST_F(BakeServiceTest, ShardsInTheCacheMergeIntoTheSameBake) {
  const bake::BakeCache cache(cache_dir());
  const uint32_t V = uint32_t(bunny().positions.size());
  const bake::BakeOutputs direct = bake::run_bake(bunny(), nullptr, small_settings());
  std::vector<std::string> shard_paths;
  for (auto [b, e] : {std::pair{0u, 700u}, std::pair{500u, V}}) {
    bake::BakeSettings st = small_settings();
    st.vertex_begin = b;
    st.vertex_end = e;
    shard_paths.push_back(cache.store_shard(bunny(), st, bake::run_shard(bunny(), nullptr, st)));
    ASSERT_TRUE(cache.load_shard(bunny(), st).has_value());
  }
  ASSERT_EQ(cache.list_shards(bunny(), small_settings()).size(), 2u);
  bool hit = true;
  const bake::BakeOutputs merged = bake::load_or_bake(cache, bunny(), nullptr, small_settings(), {}, &hit);
  EXPECT_FALSE(hit);
  EXPECT_EQ(merged.rays, 0u);
  EXPECT_EQ(merged.shards_used, 2u);
  EXPECT_EQ(merged.shard_vertices, V);
  expect_same_bake(direct, merged);
  EXPECT_EQ(cache.list_shards(bunny(), small_settings()).size(), 2u) << "shards a user made stay";

  // Damage the second shard: the bake warns, traces [700, V) itself and still agrees.
  fs::remove(cache.path_for(bunny(), small_settings()));
  fs::resize_file(shard_paths[1], fs::file_size(shard_paths[1]) - 10);
  WarningCapture capture;
  const bake::BakeOutputs retraced = bake::load_or_bake(cache, bunny(), nullptr, small_settings());
  ASSERT_EQ(capture.warnings.size(), 1u);
  EXPECT_NE(capture.warnings[0].find(shard_paths[1]), std::string::npos) << capture.warnings[0];
  EXPECT_EQ(retraced.shards_used, 1u);
  EXPECT_EQ(retraced.shard_vertices, 700u);
  EXPECT_EQ(retraced.rays, uint64_t(V - 700) * 64);
  expect_same_bake(direct, retraced);
}

// The visibility section reconstructs the SSDF maps with the residual its eigenvalues predict, and
// the statistics are those of the stored reconstruction.
TEST_F(BakeServiceTest, VisibilityReconstructsTheSsdfMaps) {
  const bake::BakeOutputs out = bake::run_bake(bunny(), nullptr, small_settings());
  const bake::VisibilityBake& vis = out.visibility;
  EXPECT_EQ(vis.resolution, 8u);
  EXPECT_EQ(vis.terms, 32u);
  EXPECT_GT(vis.explained_variance, 0.9);
  bake::BakeSettings st = small_settings();
  st.vertex_begin = 0;
  const bake::MapShard shard = bake::run_shard(bunny(), nullptr, st);
  const uint32_t sampled = std::min<uint32_t>(out.vertices, bake::kStatisticsVertices);
  std::vector<bool> is_sampled(out.vertices, false);
  for (uint32_t i = 0; i < sampled; ++i) is_sampled[uint64_t(i) * out.vertices / sampled] = true;
  double residual = 0.0;
  uint64_t wrong_sign = 0, wrong_class = 0;
  for (uint32_t v = 0; v < out.vertices; ++v)
    for (uint32_t t = 0; t < vis.texels; ++t) {
      float a = vis.mean[t];
      for (uint32_t j = 0; j < vis.terms; ++j) a += vis.coefficients[v * vis.terms + j] * vis.eigenvectors[j * vis.texels + t];
      const float truth = shard.visibility[size_t(v) * vis.texels + t];
      ASSERT_LE(std::abs(truth), float(M_PI) + 1e-6f);
      residual += (double(a) - truth) * (double(a) - truth);
      if (is_sampled[v]) wrong_sign += (a > 0.0f) == std::signbit(truth);
      // R_v = R here, so the visibility texel is the map texel; a nonzero half float is a hit.
      if (is_sampled[v]) wrong_class += (shard.maps[size_t(v) * vis.texels + t] != 0) != (a <= 0.0f);
    }
  residual /= out.vertices;
  double kept = 0.0;
  for (float e : vis.eigenvalues) kept += e;
  EXPECT_NEAR(residual, vis.total_variance - kept, 2e-3 * vis.total_variance);
  EXPECT_EQ(out.statistics.sampled_vertices, sampled);
  EXPECT_LT(out.statistics.visibility_sign_flips, 0.1);
  EXPECT_DOUBLE_EQ(out.statistics.visibility_sign_flips, double(wrong_sign) / (double(sampled) * vis.texels));
  EXPECT_DOUBLE_EQ(out.statistics.class_flips_by_visibility, double(wrong_class) / (double(sampled) * vis.texels));
  EXPECT_LT(out.statistics.class_flips_by_visibility, out.statistics.class_flips)
      << "the visibility's sign tells hit from miss better than the distances do";
  EXPECT_GT(out.statistics.mean_relative_error, 0.0);
  EXPECT_GE(out.statistics.p99_relative_error, out.statistics.median_relative_error);
  EXPECT_GT(out.statistics.within_10_percent, 0.0);
  EXPECT_LE(out.statistics.within_10_percent, 1.0);
  EXPECT_GT(out.statistics.class_flips, 0.0);
  EXPECT_LT(out.statistics.class_flips, 0.5);
}

TEST_F(BakeServiceTest, BadSettingsAreInputErrorsNamingEveryProblem) {
  bake::BakeSettings st = small_settings();
  st.maps.resolution = 0;
  st.vertex_end = 999999;
  st.max_residual = 1.5;
  try {
    bake::run_bake(bunny(), nullptr, st);
    FAIL() << "no error";
  } catch (const InputError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("resolution 0"), std::string::npos) << m;
    EXPECT_NE(m.find("999999"), std::string::npos) << m;
    EXPECT_NE(m.find("max_residual 1.5"), std::string::npos) << m;
  }
  st = small_settings();
  st.terms = 65;  // 8x8 maps have 64 texels
  EXPECT_THROW(bake::run_bake(bunny(), nullptr, st), InputError);
}

TEST_F(BakeServiceTest, UnreadableEntryIsRethrownNotRebaked) {
  const bake::BakeCache cache(cache_dir());
  fs::create_directories(cache.path_for(bunny(), small_settings()));  // a folder where the file should be
  try {
    cache.load(bunny(), small_settings());
    FAIL() << "no error";
  } catch (const bake::BakeFileError& e) {
    EXPECT_EQ(e.kind(), bake::BakeFileErrorKind::Unreadable) << e.what();
  }
}

TEST_F(BakeServiceTest, StoreRemovesOnlyStaleTemporaryFiles) {
  const bake::BakeCache cache(cache_dir());
  fs::create_directories(cache_dir());
  const std::string entry = cache.path_for(bunny(), small_settings());
  const std::string stale = entry + ".tmp-999999-deadbeef", fresh = entry + ".tmp-999998-cafef00d";
  std::ofstream(stale) << "partial";
  std::ofstream(fresh) << "partial";
  fs::last_write_time(stale, fs::file_time_type::clock::now() - std::chrono::hours(1));
  bake::load_or_bake(cache, bunny(), nullptr, small_settings());
  EXPECT_FALSE(fs::exists(stale)) << "a killed writer's file an hour old";
  EXPECT_TRUE(fs::exists(fresh)) << "a file another bake may still be writing";
  EXPECT_EQ(cache.remove_stale_temporaries(0.0), 1u);
  EXPECT_EQ(file_names(cache_dir()).size(), 1u);
}

// A bake killed in each stage (maps, PCA) by SIGKILL from its own progress callback, in a forked
// child: the cache then holds no entry that loads, and the next run bakes and stores cleanly.
// A plain fork rather than a death test, as in bake_file_test; the parent waits with a deadline.
TEST_F(BakeServiceTest, KilledBakeLeavesNoEntryThatLoadsAndTheRerunSucceeds) {
  const bake::BakeCache cache(cache_dir());
  const bake::BakeSettings st = small_settings();
  for (bake::BakeStage kill_in : {bake::BakeStage::Maps, bake::BakeStage::Pca}) {
    SCOPED_TRACE(bake::to_string(kill_in));
    const pid_t pid = ::fork();
    ASSERT_GE(pid, 0) << std::strerror(errno);
    if (pid == 0) {
      bake::load_or_bake(cache, bunny(), nullptr, st, [&](const bake::BakeProgress& p) {
        const bool midway = p.stage == kill_in && (kill_in == bake::BakeStage::Maps ? p.done >= p.total / 2 && p.done > 0 : p.done >= 2);
        if (midway) ::raise(SIGKILL);
      });
      ::_exit(0);  // not killed: the parent sees exit status 0 and fails
    }
    int status = 0;
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
    pid_t r = 0;
    while ((r = ::waitpid(pid, &status, WNOHANG)) == 0 && std::chrono::steady_clock::now() < deadline)
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    if (r == 0) {
      ::kill(pid, SIGKILL);
      ::waitpid(pid, &status, 0);
      FAIL() << "the child bake did not finish in 120 s";
    }
    ASSERT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL) << "status " << status;
    WarningCapture capture;
    EXPECT_FALSE(cache.load(bunny(), st).has_value());
    EXPECT_TRUE(capture.warnings.empty());
  }
  bool hit = true;
  const bake::BakeOutputs out = bake::load_or_bake(cache, bunny(), nullptr, st, {}, &hit);
  EXPECT_FALSE(hit);
  EXPECT_EQ(out.terms, 8u);
  bake::load_or_bake(cache, bunny(), nullptr, st, {}, &hit);
  EXPECT_TRUE(hit);
}

// With checkpoints, a bake killed midway through the maps resumes: the rerun reads the checkpoint
// shards, traces only the rest, gives the same bake as an uninterrupted one and removes them.
TEST_F(BakeServiceTest, KilledBakeWithCheckpointsResumes) {
  const bake::BakeCache cache(cache_dir());
  bake::BakeSettings st = small_settings();
  st.checkpoint_vertices = 256;
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0) << std::strerror(errno);
  if (pid == 0) {
    bake::load_or_bake(cache, bunny(), nullptr, st, [&](const bake::BakeProgress& p) {
      if (p.stage == bake::BakeStage::Maps && p.done >= p.total / 2) ::raise(SIGKILL);
    });
    ::_exit(0);
  }
  int status = 0;
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL) << "status " << status;
  EXPECT_FALSE(cache.load(bunny(), st).has_value());
  const auto entries = cache.list_shards(bunny(), st);
  ASSERT_GE(entries.size(), 3u) << "at least 768 of 1,839 vertices were checkpointed";
  for (const auto& e : entries) EXPECT_TRUE(e.checkpoint) << e.path;
  bool hit = true;
  const bake::BakeOutputs resumed = bake::load_or_bake(cache, bunny(), nullptr, st, {}, &hit);
  EXPECT_FALSE(hit);
  EXPECT_EQ(resumed.shard_vertices, uint32_t(entries.size()) * 256);
  EXPECT_EQ(resumed.rays, uint64_t(bunny().positions.size() - resumed.shard_vertices) * 64);
  expect_same_bake(bake::run_bake(bunny(), nullptr, small_settings()), resumed);
  EXPECT_TRUE(cache.list_shards(bunny(), st).empty()) << "checkpoints are removed once the bake is stored";
}
