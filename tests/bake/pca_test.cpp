// PCA by block power iteration (bake/pca.h) against the exact dense reference and against data whose
// spectrum is known by construction. Its speed on real maps is measured by tools/bench_pca.
#include "bake/pca.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <numbers>
#include <random>
#include <thread>

#include <fmt/format.h>

#include "core/error.h"
#include "support/pca_data.h"

namespace sgb::bake {
namespace {

using test::Data;
using test::exact_spectrum_data;
using test::geometric;
using test::random_mean;
using test::random_orthonormal;
using test::sampled_data;
using test::max_orthonormality_error;
using test::all_finite;

// Data with a known spectrum: tests/support/pca_data.h.

// ---------------------------------------------------------------------------------------------------
// Checks.

std::span<const double> rows_of(const std::vector<double>& v, uint32_t first, uint32_t count, uint32_t m) {
  return std::span<const double>(v).subspan(size_t(first) * m, size_t(count) * m);
}

double angle(const std::vector<double>& a, uint32_t a_first, uint32_t a_count, const std::vector<double>& b,
             uint32_t b_first, uint32_t b_count, uint32_t m) {
  return subspace_angle(rows_of(a, a_first, a_count, m), a_count, rows_of(b, b_first, b_count, m), b_count, m);
}

double max_abs_difference(const std::vector<double>& a, const std::vector<double>& b) {
  EXPECT_EQ(a.size(), b.size());
  double worst = 0.0;
  for (size_t i = 0; i < std::min(a.size(), b.size()); ++i) worst = std::max(worst, std::abs(a[i] - b[i]));
  return worst;
}

bool bit_identical(const std::vector<double>& a, const std::vector<double>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0;
}

std::string describe(const PcaResult& pca) {
  std::string s = fmt::format("{} iterations, {}", pca.iterations, pca.converged ? "converged" : "not converged");
  if (!pca.history.empty() && pca.history.back().angle_rad)
    s += fmt::format(", last eigenvalue change {:.3g}, last angle {:.3g} rad", *pca.history.back().eigenvalue_change,
                     *pca.history.back().angle_rad);
  return s;
}

PcaOptions options_for(uint32_t k, uint32_t threads = 1) {
  PcaOptions o;
  o.components = k;
  o.threads = threads;
  return o;
}

// ---------------------------------------------------------------------------------------------------
// Known spectrum, against the exact reference.

class KnownSpectrum : public ::testing::TestWithParam<uint32_t> {};

TEST_P(KnownSpectrum, MatchesExactDense) {
  const uint32_t k = GetParam();
  const uint32_t m = 200;
  const auto basis = random_orthonormal(m, m, 11);
  const auto mean = random_mean(m, 12);
  const Data data = sampled_data(2000, basis, geometric(m, 1.0, 0.8), 1e-3, mean, 13);
  const auto source = data.source();

  const PcaResult exact = exact_pca_dense(source, k, 1);
  const PcaResult pca = pca_power_iteration(source, options_for(k, 2));
  SCOPED_TRACE(describe(pca));
  EXPECT_TRUE(pca.converged);
  EXPECT_TRUE(all_finite(pca));
  EXPECT_LE(max_orthonormality_error(pca), 1e-12);

  // The mean against a plain double sum.
  for (uint32_t j = 0; j < m; ++j) {
    double sum = 0.0;
    for (uint64_t r = 0; r < data.rows; ++r) sum += double(data.values[r * m + j]);
    ASSERT_NEAR(pca.mean[j], sum / double(data.rows), 1e-12 * std::abs(pca.mean[j])) << "column " << j;
  }
  EXPECT_NEAR(pca.total_variance, exact.total_variance, 1e-12 * exact.total_variance);

  const double top_angle = angle(pca.eigenvectors, 0, k, exact.eigenvectors, 0, k, m);
  EXPECT_LE(top_angle, 1e-3);
  double worst_value = 0.0, worst_vector = 0.0;
  for (uint32_t i = 0; i < k; ++i) {
    worst_value = std::max(worst_value, std::abs(pca.eigenvalues[i] - exact.eigenvalues[i]) / exact.eigenvalues[i]);
    worst_vector = std::max(worst_vector, angle(pca.eigenvectors, i, 1, exact.eigenvectors, i, 1, m));
    EXPECT_NEAR(pca.explained_ratio[i], exact.explained_ratio[i], 1e-4 * exact.explained_ratio[i]);
  }
  EXPECT_LE(worst_value, 1e-4);
  // Eigenvalues 20% apart: every vector is well defined, and the sign convention makes them agree.
  EXPECT_LE(worst_vector, 1e-3);
  EXPECT_LE(max_abs_difference(pca.eigenvectors, exact.eigenvectors), 1e-3);
  std::printf("k = %u: %s; top-k angle %.3g rad, eigenvalues within %.3g, vectors within %.3g rad\n", k,
              describe(pca).c_str(), top_angle, worst_value, worst_vector);
}

INSTANTIATE_TEST_SUITE_P(Pca, KnownSpectrum, ::testing::Values(8u, 16u));

// ---------------------------------------------------------------------------------------------------
// Repeated eigenvalues: test what is well defined.

TEST(Pca, ClusterInsideBlockGivesItsSubspace) {
  const uint32_t m = 120, k = 8;
  std::vector<double> lambda = {10, 7, 5, 5, 5, 5, 3, 2};  // a cluster of 4 at 2..5
  for (double e : geometric(30, 1.0, 0.7)) lambda.push_back(e);
  const auto basis = random_orthonormal(uint32_t(lambda.size()), m, 21);
  const Data data = exact_spectrum_data(1000, basis, lambda, random_mean(m, 22), 23);
  const PcaResult pca = pca_power_iteration(data.source(), options_for(k));
  SCOPED_TRACE(describe(pca));
  EXPECT_TRUE(pca.converged);  // the top-8 subspace is well defined (gap 2 : 1)
  EXPECT_TRUE(all_finite(pca));
  EXPECT_LE(max_orthonormality_error(pca), 1e-12);
  for (uint32_t i = 0; i < k; ++i) EXPECT_NEAR(pca.eigenvalues[i], lambda[i], 1e-5 * lambda[i]) << i;
  EXPECT_LE(angle(pca.eigenvectors, 0, k, basis, 0, k, m), 1e-4);
  EXPECT_LE(angle(pca.eigenvectors, 2, 4, basis, 2, 4, m), 1e-4);  // the cluster's span, not its vectors
  for (uint32_t i : {0u, 1u, 6u, 7u}) EXPECT_LE(angle(pca.eigenvectors, i, 1, basis, i, 1, m), 1e-4) << i;
}

TEST(Pca, ClusterStraddlingComponentBoundaryTerminates) {
  // Eigenvalues 6..9 equal: the top-8 subspace is not defined (any 2 of the cluster's 4 directions will
  // do). Defined: the eigenvalues, the top-6 subspace, and that vectors 6 and 7 lie in the top-10 span.
  const uint32_t m = 120, k = 8;
  std::vector<double> lambda = {10, 8, 6, 5, 4, 3, 2, 2, 2, 2};
  for (double e : geometric(30, 1.0, 0.6)) lambda.push_back(e);
  const auto basis = random_orthonormal(uint32_t(lambda.size()), m, 31);
  const Data data = exact_spectrum_data(1000, basis, lambda, random_mean(m, 32), 33);
  PcaOptions options = options_for(k);
  options.max_iterations = 40;
  const PcaResult pca = pca_power_iteration(data.source(), options);
  SCOPED_TRACE(describe(pca));
  std::printf("straddling cluster: %s, boundary gap %.3g\n", describe(pca).c_str(), pca.boundary_gap.value_or(-1));
  EXPECT_LE(pca.iterations, 40u);
  EXPECT_EQ(pca.converged, pca.stop == PcaStop::Converged);
  EXPECT_TRUE(all_finite(pca));
  EXPECT_LE(max_orthonormality_error(pca), 1e-12);
  ASSERT_TRUE(pca.boundary_gap.has_value());
  EXPECT_LT(*pca.boundary_gap, 1e-5);  // tells the caller why the subspace may not settle
  for (uint32_t i = 0; i < k; ++i) EXPECT_NEAR(pca.eigenvalues[i], lambda[i], 1e-5 * lambda[i]) << i;
  EXPECT_LE(angle(pca.eigenvectors, 0, 6, basis, 0, 6, m), 1e-4);
  EXPECT_LE(angle(pca.eigenvectors, 6, 2, basis, 0, 10, m), 1e-4);
}

TEST(Pca, ClusterStraddlingBlockBoundaryConverges) {
  // Block of 8 + 4 = 12 vectors, cluster at 10..13: the block's own subspace is not defined, but the
  // top 8 converge as (lambda_13 / lambda_8)^it = 2^-it.
  const uint32_t m = 120, k = 8;
  std::vector<double> lambda = {10, 8, 6, 5, 4, 3, 2.5, 2, 1.6, 1.3, 1, 1, 1, 1};
  for (double e : geometric(30, 0.5, 0.7)) lambda.push_back(e);
  const auto basis = random_orthonormal(uint32_t(lambda.size()), m, 41);
  const Data data = exact_spectrum_data(1000, basis, lambda, random_mean(m, 42), 43);
  PcaOptions options = options_for(k);
  options.oversampling = 4;
  const PcaResult pca = pca_power_iteration(data.source(), options);
  SCOPED_TRACE(describe(pca));
  EXPECT_EQ(pca.block, 12u);
  EXPECT_TRUE(pca.converged);
  EXPECT_TRUE(all_finite(pca));
  for (uint32_t i = 0; i < k; ++i) {
    EXPECT_NEAR(pca.eigenvalues[i], lambda[i], 1e-5 * lambda[i]) << i;
    EXPECT_LE(angle(pca.eigenvectors, i, 1, basis, i, 1, m), 1e-3) << i;
  }
}

// ---------------------------------------------------------------------------------------------------
// Rank deficiency and degenerate inputs.

TEST(Pca, RankDeficientDataReconstructsExactly) {
  // Rank 3 in small integers, so that float storage is exact and the centred rank is exactly 3.
  const uint32_t m = 40, k = 8;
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
  const PcaResult pca = pca_power_iteration(source, options_for(k));
  const PcaResult exact = exact_pca_dense(source, k, 1);
  SCOPED_TRACE(describe(pca));
  EXPECT_TRUE(pca.converged);  // the zero eigenvalues take no part in the convergence test
  EXPECT_TRUE(all_finite(pca));
  EXPECT_LE(max_orthonormality_error(pca), 1e-12);
  for (uint32_t i = 0; i < 3; ++i) EXPECT_NEAR(pca.eigenvalues[i], exact.eigenvalues[i], 1e-10 * exact.eigenvalues[i]);
  for (uint32_t i = 3; i < k; ++i) EXPECT_LE(pca.eigenvalues[i], 1e-12 * pca.eigenvalues[0]) << i;
  EXPECT_LE(angle(pca.eigenvectors, 0, 3, exact.eigenvectors, 0, 3, m), 1e-10);
  EXPECT_LE(residual_variance_ratio(pca, 3), 1e-12);
  EXPECT_EQ(components_for_residual(pca, 1e-10), 3u);

  const std::vector<double> c = project_rows(pca, source, 0, 1);
  std::vector<double> x(m);
  double worst = 0.0;
  for (uint64_t r = 0; r < n; ++r) {
    for (uint32_t used : {3u, k}) {
      reconstruct_row(pca, std::span<const double>(c).subspan(r * k, used), x);
      for (uint32_t j = 0; j < m; ++j) worst = std::max(worst, std::abs(x[j] - double(data.values[r * m + j])));
    }
  }
  EXPECT_LE(worst, 1e-10);  // values are up to ~60
}

void expect_zero_variance_result(const PcaResult& pca, const std::vector<float>& row, uint32_t k) {
  SCOPED_TRACE(describe(pca));
  EXPECT_TRUE(all_finite(pca));
  EXPECT_TRUE(pca.converged);
  EXPECT_EQ(pca.total_variance, 0.0);
  for (uint32_t j = 0; j < row.size(); ++j) EXPECT_EQ(pca.mean[j], double(row[j]));
  for (uint32_t i = 0; i < k; ++i) {
    EXPECT_EQ(pca.eigenvalues[i], 0.0);
    EXPECT_EQ(pca.explained_ratio[i], 0.0);
  }
  EXPECT_LE(max_orthonormality_error(pca), 1e-12);
  EXPECT_EQ(residual_variance_ratio(pca, 0), 0.0);  // the mean alone reconstructs the data
  EXPECT_EQ(components_for_residual(pca, 0.0), 0u);
}

TEST(Pca, OneRow) {
  const std::vector<float> row = {1.5f, -2.0f, 3.25f, 0.0f, 7.0f, 1e-3f, 2.0f, 9.0f, -1.0f, 4.0f};
  const MatrixRowSource source(1, uint32_t(row.size()), row);
  expect_zero_variance_result(pca_power_iteration(source, options_for(3)), row, 3);
  expect_zero_variance_result(exact_pca_dense(source, 3, 1), row, 3);
}

TEST(Pca, IdenticalRowsHaveZeroVariance) {
  const std::vector<float> row = {0.25f, 8.0f, 3.0f, 3.0f, 1.0f, 0.5f, 6.0f};
  std::vector<float> values;
  for (int r = 0; r < 50; ++r) values.insert(values.end(), row.begin(), row.end());
  const MatrixRowSource source(50, uint32_t(row.size()), values);
  expect_zero_variance_result(pca_power_iteration(source, options_for(4, 2)), row, 4);
}

TEST(Pca, MoreComponentsThanColumnsIsAnError) {
  const std::vector<float> values(20 * 5, 1.0f);
  const MatrixRowSource source(20, 5, values, "five-texel maps");
  for (int method = 0; method < 2; ++method) {
    try {
      if (method == 0) pca_power_iteration(source, options_for(8));
      else exact_pca_dense(source, 8);
      FAIL() << "expected an InputError";
    } catch (const InputError& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find("five-texel maps"), std::string::npos) << what;
      EXPECT_NE(what.find("components (8) exceeds the columns (5)"), std::string::npos) << what;
      EXPECT_NE(what.find("ask for at most 5"), std::string::npos) << what;
    }
  }
}

TEST(Pca, AsManyComponentsAsColumnsClampsTheBlock) {
  const uint32_t m = 6;
  const Data data = sampled_data(500, random_orthonormal(m, m, 61), {5, 4, 3, 2, 1, 0.5}, 0.0, random_mean(m, 62), 63);
  const PcaResult pca = pca_power_iteration(data.source(), options_for(m));
  const PcaResult exact = exact_pca_dense(data.source(), m, 1);
  EXPECT_EQ(pca.block, m);  // 6 + 8 clamped to 6
  EXPECT_FALSE(pca.boundary_gap.has_value());
  EXPECT_TRUE(pca.converged);
  for (uint32_t i = 0; i < m; ++i) EXPECT_NEAR(pca.eigenvalues[i], exact.eigenvalues[i], 1e-10 * exact.eigenvalues[i]);
  EXPECT_NEAR(pca.cumulative_ratio[m - 1], 1.0, 1e-12);
}

TEST(Pca, BadOptionsAreListedTogether) {
  const std::vector<float> values(10 * 4, 1.0f);
  const MatrixRowSource source(10, 4, values);
  PcaOptions options;
  options.components = 0;
  options.max_iterations = 0;
  options.batch_rows = 0;
  options.angle_tolerance_rad = std::nan("");
  try {
    pca_power_iteration(source, options);
    FAIL() << "expected an InputError";
  } catch (const InputError& e) {
    const std::string what = e.what();
    for (const char* field : {"components", "max_iterations", "batch_rows", "angle_tolerance_rad"})
      EXPECT_NE(what.find(field), std::string::npos) << field << " missing from: " << what;
  }
}

TEST(Pca, NonFiniteValueIsNamed) {
  std::vector<float> values(20 * 6, 1.0f);
  values[7 * 6 + 3] = std::nanf("");
  const MatrixRowSource source(20, 6, values, "maps.bin");
  try {
    pca_power_iteration(source, options_for(2));
    FAIL() << "expected an InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("maps.bin: row 7 column 3 is nan"), std::string::npos) << e.what();
  }
}

TEST(Pca, BrokenSourceIsNamed) {
  struct ShortBatches final : RowSource {
    std::vector<float> values = std::vector<float>(10 * 4, 1.0f);
    uint64_t rows() const override { return 10; }
    uint32_t columns() const override { return 4; }
    void visit(uint64_t first, uint64_t count, const RowBatchFn& f) const override {
      f(RowBatch{first, count, std::span<const float>(values).first(count * 4 - 1)});  // one value short
    }
    std::string name() const override { return "short source"; }
  };
  try {
    pca_power_iteration(ShortBatches{}, options_for(2));
    FAIL() << "expected an Error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("short source"), std::string::npos) << e.what();
  }
}

TEST(Pca, MaxIterationsIsReported) {
  const uint32_t m = 50;
  const Data data =
      sampled_data(300, random_orthonormal(m, m, 71), geometric(m, 1.0, 0.97), 0.0, random_mean(m, 72), 73);
  PcaOptions options = options_for(8);
  options.max_iterations = 2;
  options.eigenvalue_tolerance = 0.0;
  options.angle_tolerance_rad = 0.0;
  const PcaResult pca = pca_power_iteration(data.source(), options);
  EXPECT_EQ(pca.iterations, 2u);
  EXPECT_FALSE(pca.converged);
  EXPECT_EQ(pca.stop, PcaStop::MaxIterations);
  ASSERT_EQ(pca.history.size(), 2u);
  EXPECT_FALSE(pca.history[0].angle_rad.has_value());
  EXPECT_TRUE(pca.history[1].angle_rad.has_value());
}

// ---------------------------------------------------------------------------------------------------
// Determinism and streaming.

// 1000 x 150: neither the rows nor the columns are multiples of the tiles or the batches.
Data mixed_data() {
  const uint32_t m = 150;
  return sampled_data(1003, random_orthonormal(m, m, 81), geometric(m, 1.0, 0.85), 1e-3, random_mean(m, 82), 83);
}

TEST(Pca, SameSeedIsBitIdenticalForAnyThreadCount) {
  const Data data = mixed_data();
  const auto source = data.source();
  PcaOptions options = options_for(16, 1);
  const PcaResult one = pca_power_iteration(source, options);
  for (uint32_t threads : {1u, 2u, 3u}) {
    options.threads = threads;
    const PcaResult other = pca_power_iteration(source, options);
    SCOPED_TRACE(fmt::format("{} threads", threads));
    EXPECT_EQ(other.iterations, one.iterations);
    EXPECT_TRUE(bit_identical(other.mean, one.mean));
    EXPECT_TRUE(bit_identical(other.eigenvectors, one.eigenvectors));
    EXPECT_TRUE(bit_identical(other.eigenvalues, one.eigenvalues));
    EXPECT_EQ(std::bit_cast<uint64_t>(other.total_variance), std::bit_cast<uint64_t>(one.total_variance));
    EXPECT_TRUE(bit_identical(project_rows(other, source, 0, threads), project_rows(one, source, 0, 1)));
  }
  // Another seed: another start, the same answer to the tolerances.
  options.seed = 12345;
  const PcaResult reseeded = pca_power_iteration(source, options);
  EXPECT_LE(angle(reseeded.eigenvectors, 0, 16, one.eigenvectors, 0, 16, data.columns), 1e-3);
}

TEST(Pca, BatchSizeDoesNotChangeTheResult) {
  const Data data = mixed_data();
  const auto source = data.source();
  PcaOptions options = options_for(16, 1);
  const PcaResult reference = pca_power_iteration(source, options);
  auto compare = [&](const PcaResult& other, const std::string& what) {
    SCOPED_TRACE(what);
    EXPECT_EQ(other.iterations, reference.iterations);
    const double d = std::max({max_abs_difference(other.mean, reference.mean),
                               max_abs_difference(other.eigenvectors, reference.eigenvectors),
                               max_abs_difference(other.eigenvalues, reference.eigenvalues)});
    EXPECT_LE(d, 1e-12);
    // In fact every sum runs in the same order whatever the batches: bit-identical.
    EXPECT_TRUE(bit_identical(other.eigenvectors, reference.eigenvectors));
  };
  for (uint64_t batch : {1ull, 7ull, 100ull, 5000ull}) {
    options.batch_rows = batch;
    compare(pca_power_iteration(source, options), fmt::format("batch_rows {}", batch));
  }
  // A generator that never holds more than 3 rows, visited in batches of 64.
  const GeneratedRowSource generated(data.rows, data.columns, [&](uint64_t row, std::span<float> out) {
    std::copy_n(data.values.begin() + row * data.columns, data.columns, out.begin());
  }, 3);
  options.batch_rows = 64;
  options.threads = 2;
  compare(pca_power_iteration(generated, options), "generator, 3-row buffer, 2 threads");
}

// ---------------------------------------------------------------------------------------------------
// Coefficients and reconstruction.

TEST(Pca, CoefficientsReconstructWithThePredictedResidual) {
  const uint32_t m = 150, k = 16;
  const Data data =
      sampled_data(1500, random_orthonormal(m, m, 91), geometric(m, 1.0, 0.85), 1e-3, random_mean(m, 92), 93);
  const auto source = data.source();
  const PcaResult pca = pca_power_iteration(source, options_for(k, 2));

  // Streamed per batch; the batches cover every row once, in order.
  std::vector<double> c(data.rows * k, std::nan(""));
  uint64_t next = 0;
  project_rows(pca, source, [&](uint64_t first, uint64_t count, std::span<const double> coefficients) {
    EXPECT_EQ(first, next);
    ASSERT_EQ(coefficients.size(), count * k);
    std::copy(coefficients.begin(), coefficients.end(), c.begin() + first * k);
    next = first + count;
  }, 0, 2, 100);
  EXPECT_EQ(next, data.rows);
  EXPECT_TRUE(bit_identical(c, project_rows(pca, source, 0, 1)));

  // The coefficients are centred, decorrelated, with the eigenvalues as variances.
  for (uint32_t i = 0; i < k; ++i)
    for (uint32_t l = 0; l <= i; ++l) {
      double s = 0.0;
      for (uint64_t r = 0; r < data.rows; ++r) s += c[r * k + i] * c[r * k + l];
      s /= double(data.rows);
      EXPECT_NEAR(s, i == l ? pca.eigenvalues[i] : 0.0, 1e-9 * pca.eigenvalues[0]) << i << ", " << l;
    }

  // Mean squared reconstruction error over rows = residual variance, for every truncation.
  std::vector<double> x(m);
  for (uint32_t used : {0u, 4u, 8u, 16u}) {
    double sq = 0.0;
    for (uint64_t r = 0; r < data.rows; ++r) {
      reconstruct_row(pca, std::span<const double>(c).subspan(r * k, used), x);
      for (uint32_t j = 0; j < m; ++j) {
        const double e = x[j] - double(data.values[r * m + j]);
        sq += e * e;
      }
    }
    const double measured = sq / double(data.rows);
    EXPECT_NEAR(measured, residual_variance(pca, used), 1e-9 * pca.total_variance) << used << " components";
    EXPECT_NEAR(residual_variance_ratio(pca, used), used == 0 ? 1.0 : 1.0 - pca.cumulative_ratio[used - 1], 1e-15);
  }
  // Choosing N_D: the smallest count that meets the target.
  const double target = residual_variance_ratio(pca, 10) * 1.0000001;
  EXPECT_EQ(components_for_residual(pca, target), 10u);
  EXPECT_FALSE(components_for_residual(pca, 0.0).has_value());
}

// ---------------------------------------------------------------------------------------------------
// Building blocks.

TEST(Pca, SymmetricEigenRecoversAKnownDecomposition) {
  const uint32_t n = 30;
  const auto u = random_orthonormal(n, n, 101);
  std::vector<double> lambda = geometric(n, 100.0, 0.7);
  lambda[4] = lambda[5] = lambda[6];  // a repeated eigenvalue
  lambda[n - 1] = 0.0;
  lambda[n - 2] = -3.0;  // indefinite
  std::vector<double> a(n * n, 0.0);
  for (uint32_t i = 0; i < n; ++i)
    for (uint32_t r = 0; r < n; ++r)
      for (uint32_t c = 0; c < n; ++c) a[r * n + c] += lambda[i] * u[i * n + r] * u[i * n + c];
  std::vector<double> vectors;
  const std::vector<double> values = symmetric_eigen(a, n, vectors);
  std::vector<double> sorted = lambda;
  std::sort(sorted.begin(), sorted.end(), std::greater<>());
  for (uint32_t i = 0; i < n; ++i) {
    EXPECT_NEAR(values[i], sorted[i], 1e-12 * 100.0) << i;
    for (uint32_t r = 0; r < n; ++r) {  // A v = lambda v
      double av = 0.0;
      for (uint32_t c = 0; c < n; ++c) av += a[r * n + c] * vectors[i * n + c];
      EXPECT_NEAR(av, values[i] * vectors[i * n + r], 1e-12 * 100.0);
    }
  }
  // The zero matrix: no rotation, no NaN.
  const std::vector<double> zero(16, 0.0);
  EXPECT_EQ(symmetric_eigen(zero, 4, vectors), std::vector<double>(4, 0.0));
}

TEST(Pca, SubspaceAngleIsAccurateWhenSmall) {
  const uint32_t m = 5;
  for (double t : {1e-9, 1e-5, 0.3, 1.5}) {
    const std::vector<double> a = {std::cos(t), std::sin(t), 0, 0, 0};
    const std::vector<double> b = {1, 0, 0, 0, 0, 0, 0, 1, 0, 0};
    EXPECT_NEAR(subspace_angle(a, 1, b, 2, m), t, 1e-15 + 1e-12 * t) << t;
  }
}

TEST(Pca, StartValuesArePinned) {
  // The shader port must draw the same start block: these numbers pin the hash.
  EXPECT_EQ(pca_start_value(1, 0, 0, 0), 5089560 / 8388608.0 - 1.0);
  EXPECT_EQ(pca_start_value(1, 0, 3, 17), 6564256 / 8388608.0 - 1.0);
  EXPECT_EQ(pca_start_value(7, 2, 55, 16383), 15660748 / 8388608.0 - 1.0);
  double lo = 1.0, hi = -1.0, sum = 0.0;
  for (uint32_t j = 0; j < 100000; ++j) {
    const double v = pca_start_value(1, 0, 1, j);
    lo = std::min(lo, v), hi = std::max(hi, v), sum += v;
    ASSERT_EQ(double(float(v)), v);  // exact in float
  }
  EXPECT_GE(lo, -1.0);
  EXPECT_LT(hi, 1.0);
  EXPECT_NEAR(sum / 100000.0, 0.0, 0.01);
}


}  // namespace
}  // namespace sgb::bake
