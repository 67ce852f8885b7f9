// The PCA on the device (bake/device_pca.h) against the host PCA (bake/pca.h) and the exact dense
// reference, with sizes that are not multiples of the work-group sizes, the register tiles or the
// chunk, and batch budgets small enough that every pass streams several batches.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include <fmt/format.h>

#include "bake/device_pca.h"
#include "core/error.h"
#include "gpu_test_support.h"
#include "support/pca_data.h"

namespace sgb {
namespace {

using test::all_finite;
using test::GpuTest;
using test::max_orthonormality_error;

class DevicePcaTest : public GpuTest {};

// ---------------------------------------------------------------------------------------------------
// Data with a known spectrum: x_r = mean + sum_i sqrt(lambda_i) g_ri u_i + noise, g ~ N(0, 1).

using test::Data;

// rows samples of m columns with variances lambda along random orthonormal directions, plus noise.
Data sampled_data(uint64_t rows, uint32_t m, const std::vector<double>& lambda, double noise, uint64_t seed) {
  return test::sampled_data(rows, test::random_orthonormal(uint32_t(lambda.size()), m, seed), lambda, noise,
                            test::random_mean(m, seed + 1), seed + 2);
}

// ---------------------------------------------------------------------------------------------------
// Checks.

double angle(const bake::PcaResult& a, const bake::PcaResult& b, uint32_t first, uint32_t count) {
  const uint32_t m = a.columns;
  return bake::subspace_angle(std::span<const double>(a.eigenvectors).subspan(size_t(first) * m, size_t(count) * m),
                              count,
                              std::span<const double>(b.eigenvectors).subspan(size_t(first) * m, size_t(count) * m),
                              count, m);
}

double max_relative_eigenvalue_difference(const bake::PcaResult& a, const bake::PcaResult& b, uint32_t count) {
  double worst = 0.0;
  for (uint32_t i = 0; i < count; ++i)
    worst = std::max(worst, std::abs(a.eigenvalues[i] - b.eigenvalues[i]) / std::max(b.eigenvalues[i], 1e-300));
  return worst;
}

// The sign convention: each eigenvector's entry of largest magnitude (the first such) is positive.
bool canonical_signs(const bake::PcaResult& pca) {
  const uint32_t m = pca.columns;
  for (uint32_t i = 0; i < pca.components; ++i) {
    const double* v = &pca.eigenvectors[size_t(i) * m];
    uint32_t arg = 0;
    for (uint32_t j = 1; j < m; ++j)
      if (std::abs(v[j]) > std::abs(v[arg])) arg = j;
    if (v[arg] < 0.0) return false;
  }
  return true;
}

std::string describe(const bake::PcaResult& pca) {
  std::string s = fmt::format("{} iterations, {}", pca.iterations, pca.converged ? "converged" : "not converged");
  if (!pca.history.empty() && pca.history.back().angle_rad)
    s += fmt::format(", last eigenvalue change {:.3g}, last angle {:.3g} rad", *pca.history.back().eigenvalue_change,
                     *pca.history.back().angle_rad);
  return s;
}

bake::PcaOptions options_for(uint32_t k, uint32_t oversampling = 8) {
  bake::PcaOptions o;
  o.components = k;
  o.oversampling = oversampling;
  o.threads = 1;
  return o;
}

// The agreement the brief asks for: top-k subspace within 1e-3 rad, eigenvalues within 1e-4.
void expect_agreement(const bake::PcaResult& device, const bake::PcaResult& reference, uint32_t count) {
  EXPECT_LE(angle(device, reference, 0, count), 1e-3);
  EXPECT_LE(max_relative_eigenvalue_difference(device, reference, count), 1e-4);
}

// ---------------------------------------------------------------------------------------------------
// The data pass's kernels on one batch.

TEST_F(DevicePcaTest, ProjectAndAccumulateMatchTheHost) {
  const uint32_t rows = 150, columns = 333, block = 13;
  std::mt19937 g(5);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  std::vector<float> x(rows * columns), mean(columns, 0.0f), q(block * columns);
  for (float& v : x) v = u(g) < 0.3f ? 0.0f : u(g);  // like maps: misses are 0
  for (uint32_t r = 0; r < rows; ++r)
    for (uint32_t t = 0; t < columns; ++t) mean[t] += x[r * columns + t] / rows;
  for (float& v : q) v = u(g) - 0.5f;
  bake::DevicePcaProduct device(*context);
  const auto result = device.run(x, mean, q, rows, columns, block);

  // Host, double: Z, then Y from the host Z; each compared with a bound from the magnitudes of
  // the terms summed (float64 products and sums in another order).
  std::vector<double> z(rows * block), z_mag(rows * block);
  for (uint32_t r = 0; r < rows; ++r)
    for (uint32_t v = 0; v < block; ++v) {
      double s = 0.0, m = 0.0;
      for (uint32_t t = 0; t < columns; ++t) {
        const double term = (double(x[r * columns + t]) - mean[t]) * q[v * columns + t];
        s += term;
        m += std::abs(term);
      }
      z[r * block + v] = s;
      z_mag[r * block + v] = m;
      ASSERT_NEAR(result.z[r * block + v], s, 1e-13 * m) << "z row " << r << " vector " << v;
    }
  for (uint32_t v = 0; v < block; ++v)
    for (uint32_t t = 0; t < columns; ++t) {
      double s = 0.0, m = 0.0;
      for (uint32_t r = 0; r < rows; ++r) {
        const double d = double(x[r * columns + t]) - mean[t];
        s += z[r * block + v] * d;
        m += (std::abs(z[r * block + v]) + 1e-13 * z_mag[r * block + v]) * std::abs(d);
      }
      ASSERT_NEAR(result.y[v * columns + t], s, 1e-13 * m) << "y vector " << v << " column " << t;
    }
  std::printf("device PCA product: %u rows x %u columns, block %u: project %.3f ms, accumulate %.3f ms\n", rows,
              columns, block, result.project_ms, result.accumulate_ms);
}

TEST_F(DevicePcaTest, InconsistentSizesAreErrors) {
  bake::DevicePcaProduct device(*context);
  std::vector<float> x(10), mean(5), q(4);
  EXPECT_THROW(device.run(x, mean, q, 2, 5, 2), Error);  // q should be 10
}

// ---------------------------------------------------------------------------------------------------
// The whole iteration.

TEST_F(DevicePcaTest, MatchesTheHostAndTheExactPca) {
  // 203 columns (not a multiple of 4), 301 rows, block 6 + 5 = 11 (not a multiple of the tiles).
  const uint32_t m = 203, k = 6;
  const Data data = sampled_data(301, m, {40, 20, 10, 6, 4, 2.5, 1.2, 0.8, 0.5, 0.3}, 0.02, 11);
  const auto source = data.source();
  const bake::PcaOptions options = options_for(k, 5);
  const bake::PcaResult host = bake::pca_power_iteration(source, options);
  const bake::PcaResult exact = bake::exact_pca_dense(source, k, 1);
  const bake::PcaResult device = bake::device_pca_power_iteration(*context, source, options);
  SCOPED_TRACE("device: " + describe(device) + "; host: " + describe(host));
  EXPECT_TRUE(device.converged);
  EXPECT_EQ(device.stop, bake::PcaStop::Converged);
  EXPECT_TRUE(all_finite(device));
  EXPECT_TRUE(canonical_signs(device));
  EXPECT_EQ(device.rows, 301u);
  EXPECT_EQ(device.columns, m);
  EXPECT_EQ(device.components, k);
  EXPECT_EQ(device.block, 11u);
  ASSERT_EQ(device.history.size(), device.iterations);
  EXPECT_FALSE(device.history[0].angle_rad.has_value());
  EXPECT_TRUE(device.history.back().angle_rad.has_value());
  EXPECT_LE(max_orthonormality_error(device), 1e-10);
  // The mean is a float64 sum of the same floats in the same order.
  for (uint32_t j = 0; j < m; ++j) ASSERT_NEAR(device.mean[j], host.mean[j], 1e-12 * std::abs(host.mean[j])) << j;
  EXPECT_NEAR(device.total_variance, host.total_variance, 1e-5 * host.total_variance);
  expect_agreement(device, host, k);
  expect_agreement(device, exact, k);
  for (uint32_t i = 0; i < k; ++i) {
    EXPECT_NEAR(device.explained_ratio[i], host.explained_ratio[i], 1e-4 * host.explained_ratio[i]) << i;
    EXPECT_LE(angle(device, exact, i, 1), 1e-3) << i;  // gaps of at least 1.4 : 1
  }
  ASSERT_TRUE(device.boundary_gap.has_value());
  EXPECT_NEAR(*device.boundary_gap, *host.boundary_gap, 1e-3);
  // Same start block, same steps: the convergence measures follow the host's, iteration by iteration.
  EXPECT_EQ(device.iterations, host.iterations);
  for (size_t i = 1; i < std::min(device.history.size(), host.history.size()); ++i) {
    const bake::PcaIteration &d = device.history[i], &h = host.history[i];
    EXPECT_EQ(d.nonzero_components, h.nonzero_components) << "iteration " << d.iteration;
    EXPECT_NEAR(*d.angle_rad, *h.angle_rad, 1e-3 * *h.angle_rad + 1e-9) << "iteration " << d.iteration;
    EXPECT_NEAR(*d.eigenvalue_change, *h.eigenvalue_change, 1e-3 * *h.eigenvalue_change + 1e-9)
        << "iteration " << d.iteration;
  }
  std::printf("device PCA %u x %u, k %u: %s (host %s); angle to exact %.2e, eigenvalues %.2e\n", 301u, m, k,
              describe(device).c_str(), describe(host).c_str(), angle(device, exact, 0, k),
              max_relative_eigenvalue_difference(device, exact, k));
}

TEST_F(DevicePcaTest, SeveralBatchesGiveTheSameResult) {
  // 97 columns pad to 100 floats: 400 bytes a row; budgets of 7 and 64 rows (partial last batches),
  // and a source that hands out batches of 5 rows, against one batch.
  const uint32_t m = 97, k = 5;
  const Data data = sampled_data(250, m, {9, 5, 3, 2, 1.5, 0.5, 0.3, 0.2}, 0.02, 21);
  const auto whole = data.source();
  const bake::GeneratedRowSource pieces(
      data.rows, m,
      [&](uint64_t row, std::span<float> out) { std::copy_n(data.values.begin() + row * m, m, out.begin()); }, 5);
  const bake::PcaOptions options = options_for(k, 4);
  const bake::PcaResult one = bake::device_pca_power_iteration(*context, whole, options);
  const bake::PcaResult host = bake::pca_power_iteration(whole, options);
  SCOPED_TRACE(describe(one));
  EXPECT_TRUE(one.converged);
  expect_agreement(one, host, k);
  for (uint64_t rows_per_batch : {7u, 64u}) {
    bake::DevicePcaSettings settings;
    settings.max_batch_bytes = rows_per_batch * 100 * sizeof(float);
    const bake::PcaResult several = bake::device_pca_power_iteration(*context, pieces, options, settings);
    SCOPED_TRACE(fmt::format("{} rows per batch: {}", rows_per_batch, describe(several)));
    EXPECT_TRUE(several.converged);
    for (uint32_t j = 0; j < m; ++j) ASSERT_NEAR(several.mean[j], one.mean[j], 1e-12 * std::abs(one.mean[j]));
    EXPECT_NEAR(several.total_variance, one.total_variance, 1e-6 * one.total_variance);
    EXPECT_LE(angle(several, one, 0, k), 1e-5);
    EXPECT_LE(max_relative_eigenvalue_difference(several, one, k), 1e-6);
  }
}

TEST_F(DevicePcaTest, WideBlockFollowsTheHostIterationByIteration) {
  // 2,048 columns and a block of 48: one work group orthonormalising the whole block would run past
  // lavapipe's 65,535 loop iterations per invocation and be cut short silently (it was). Not converged
  // after 3 passes, so this compares the trajectories: same start, same steps, float64 throughout.
  const uint32_t m = 2048, k = 40;
  const Data data = sampled_data(300, m, {30, 20, 14, 10, 7, 5, 3.5, 2.5, 1.7, 1.2, 0.8, 0.5}, 0.05, 51);
  const auto source = data.source();
  bake::PcaOptions options = options_for(k, 8);
  options.max_iterations = 3;
  const bake::PcaResult host = bake::pca_power_iteration(source, options);
  const bake::PcaResult device = bake::device_pca_power_iteration(*context, source, options);
  EXPECT_EQ(device.iterations, 3u);
  EXPECT_TRUE(all_finite(device));
  EXPECT_LE(max_orthonormality_error(device), 1e-10);
  EXPECT_LE(angle(device, host, 0, k), 1e-8);
  EXPECT_LE(max_relative_eigenvalue_difference(device, host, k), 1e-8);
  for (size_t i = 1; i < 3; ++i)
    EXPECT_NEAR(*device.history[i].angle_rad, *host.history[i].angle_rad, 1e-8) << "iteration " << i + 1;
}

TEST_F(DevicePcaTest, RepeatedEigenvaluesGiveTheClusterSpan) {
  // A cluster of 3 equal eigenvalues inside the top 5 (its span is defined, its vectors are not), and
  // one of 2 straddling nothing: the eigenvalues and the top-5 span match the exact PCA.
  const uint32_t m = 150, k = 5;
  const Data data = sampled_data(400, m, {12, 6, 6, 6, 3, 1, 1, 0.4, 0.2}, 0.01, 31);
  const auto source = data.source();
  const bake::PcaResult exact = bake::exact_pca_dense(source, k, 1);
  const bake::PcaResult device = bake::device_pca_power_iteration(*context, source, options_for(k, 6));
  SCOPED_TRACE(describe(device));
  EXPECT_TRUE(device.converged);
  EXPECT_TRUE(all_finite(device));
  expect_agreement(device, exact, k);
  EXPECT_LE(angle(device, exact, 0, 1), 1e-3);
  EXPECT_LE(angle(device, exact, 1, 3), 1e-3);  // the cluster's span
}

TEST_F(DevicePcaTest, RankDeficientDataConvergesWithoutNan) {
  // Rank 3 in small integers (float storage exact), k = 8: five eigenvalues are zero, their directions
  // come from replacement vectors, and they take no part in the convergence test.
  const uint32_t m = 41, k = 8;
  const uint64_t n = 300;
  std::mt19937_64 rng(51);
  std::uniform_int_distribution<int> small(-4, 4);
  std::vector<int> s(n * 3), b(3 * m), mu(m);
  for (int& e : s) e = small(rng);
  for (int& e : b) e = small(rng);
  for (int& e : mu) e = 10 + small(rng);
  Data data{n, m, std::vector<float>(n * m)};
  for (uint64_t r = 0; r < n; ++r)
    for (uint32_t j = 0; j < m; ++j)
      data.values[r * m + j] = float(mu[j] + s[r * 3] * b[j] + s[r * 3 + 1] * b[m + j] + s[r * 3 + 2] * b[2 * m + j]);
  const auto source = data.source();
  const bake::PcaResult exact = bake::exact_pca_dense(source, k, 1);
  const bake::PcaResult device = bake::device_pca_power_iteration(*context, source, options_for(k));
  SCOPED_TRACE(describe(device));
  EXPECT_TRUE(device.converged);
  EXPECT_TRUE(all_finite(device));
  EXPECT_LE(max_orthonormality_error(device), 1e-10);
  EXPECT_EQ(device.history.back().nonzero_components, 3u);
  expect_agreement(device, exact, 3);
  for (uint32_t i = 3; i < k; ++i) EXPECT_LE(device.eigenvalues[i], 1e-12 * device.eigenvalues[0]) << i;
  EXPECT_LE(bake::residual_variance_ratio(device, 3), 1e-6);
}

TEST_F(DevicePcaTest, ZeroVarianceConverges) {
  const uint32_t m = 9;
  std::vector<float> values(12 * m);
  for (size_t i = 0; i < values.size(); ++i) values[i] = float(i % m) * 0.5f;  // 12 equal rows
  const bake::MatrixRowSource source(12, m, values);
  const bake::PcaResult device = bake::device_pca_power_iteration(*context, source, options_for(3, 2));
  EXPECT_TRUE(device.converged);
  EXPECT_TRUE(all_finite(device));
  EXPECT_EQ(device.total_variance, 0.0);
  for (uint32_t i = 0; i < 3; ++i) EXPECT_EQ(device.eigenvalues[i], 0.0);
  EXPECT_LE(max_orthonormality_error(device), 1e-10);
}

TEST_F(DevicePcaTest, ProjectedRowsMatchTheHost) {
  const uint32_t m = 130, k = 7;
  const Data data = sampled_data(211, m, {8, 4, 2, 1.5, 1, 0.7, 0.5, 0.3}, 0.02, 41);
  const auto source = data.source();
  const bake::PcaResult pca = bake::pca_power_iteration(source, options_for(k));
  const std::vector<double> host = bake::project_rows(pca, source, 0, 1);
  bake::DevicePcaSettings settings;
  settings.max_batch_bytes = 50 * 132 * sizeof(float);  // 50 rows a batch: 5 batches
  const std::vector<double> device = bake::device_project_rows(*context, pca, source, 0, settings);
  ASSERT_EQ(device.size(), host.size());
  double worst = 0.0, scale = 0.0;
  for (size_t i = 0; i < host.size(); ++i) {
    worst = std::max(worst, std::abs(device[i] - host[i]));
    scale = std::max(scale, std::abs(host[i]));
  }
  EXPECT_LE(worst, 1e-5 * scale);
  const std::vector<double> first3 = bake::device_project_rows(*context, pca, source, 3);
  ASSERT_EQ(first3.size(), source.rows() * 3);
  for (uint64_t r = 0; r < source.rows(); ++r)
    for (uint32_t c = 0; c < 3; ++c) EXPECT_NEAR(first3[r * 3 + c], host[r * k + c], 1e-5 * scale);
}

// ---------------------------------------------------------------------------------------------------
// Errors.

TEST_F(DevicePcaTest, RowOverTheBatchBudgetIsAnError) {
  const uint32_t m = 100;
  std::vector<float> values(4 * m, 1.0f);
  const bake::MatrixRowSource source(4, m, values);
  bake::DevicePcaSettings settings;
  settings.max_batch_bytes = m * sizeof(float) - 1;
  try {
    bake::device_pca_power_iteration(*context, source, options_for(2, 1), settings);
    FAIL() << "expected sgb::Error";
  } catch (const InputError&) {
    FAIL() << "a budget below one row is the caller's setting, not bad data: expected sgb::Error";
  } catch (const Error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("one row of 100 columns is 400 bytes"), std::string::npos) << what;
    EXPECT_NE(what.find("max_batch_bytes"), std::string::npos) << what;
  }
  EXPECT_THROW(bake::device_project_rows(*context, bake::pca_power_iteration(source, options_for(2, 1)), source, 0,
                                         settings),
               Error);
}

TEST_F(DevicePcaTest, BadInputIsAnInputError) {
  std::vector<float> values(4 * 10, 1.0f);
  values[17] = std::nanf("");
  const bake::MatrixRowSource source(4, 10, values);
  EXPECT_THROW(bake::device_pca_power_iteration(*context, source, options_for(11)), InputError);  // > columns
  std::vector<float> wide(4 * 100, 1.0f);
  const bake::MatrixRowSource wide_source(4, 100, wide);
  EXPECT_THROW(bake::device_pca_power_iteration(*context, wide_source, options_for(60, 8)), InputError);  // b > 64
  try {
    bake::device_pca_power_iteration(*context, source, options_for(2, 1));
    FAIL() << "expected sgb::InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("row 1 column 7"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace sgb
