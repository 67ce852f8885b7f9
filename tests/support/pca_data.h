#pragma once
// Test data for the PCA tests (tests/bake/pca_test.cpp, tests/gpu/device_pca_test.cpp): matrices
// with a known spectrum, and checks of a PcaResult's shape.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "bake/pca.h"

namespace sgb::test {

using bake::MatrixRowSource;
using bake::PcaResult;

struct Data {
  uint64_t rows = 0;
  uint32_t columns = 0;
  std::vector<float> values;  // rows x columns
  MatrixRowSource source() const { return MatrixRowSource(rows, columns, values, "test data"); }
};

// count orthonormal rows of length dim (modified Gram-Schmidt, twice, of Gaussian vectors).
std::vector<double> random_orthonormal(uint32_t count, uint32_t dim, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  std::vector<double> v(size_t(count) * dim);
  for (double& e : v) e = normal(rng);
  for (uint32_t i = 0; i < count; ++i) {
    double* vi = &v[size_t(i) * dim];
    for (int pass = 0; pass < 2; ++pass)
      for (uint32_t p = 0; p < i; ++p) {
        const double* vp = &v[size_t(p) * dim];
        double h = 0.0;
        for (uint32_t j = 0; j < dim; ++j) h += vp[j] * vi[j];
        for (uint32_t j = 0; j < dim; ++j) vi[j] -= h * vp[j];
      }
    double norm = 0.0;
    for (uint32_t j = 0; j < dim; ++j) norm += vi[j] * vi[j];
    norm = std::sqrt(norm);
    for (uint32_t j = 0; j < dim; ++j) vi[j] /= norm;
  }
  return v;
}

std::vector<double> random_mean(uint32_t columns, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> uniform(1.0, 3.0);  // distances: an offset well above the spread
  std::vector<double> mean(columns);
  for (double& e : mean) e = uniform(rng);
  return mean;
}

// x_r = mean + sum_i sqrt(lambda_i) z_ri u_i + noise, z ~ N(0, 1): the population covariance is
// U diag(lambda) U^T + noise^2 I; the sample's own differs by O(lambda / sqrt(rows)).
Data sampled_data(uint64_t rows, const std::vector<double>& basis, const std::vector<double>& lambda, double noise,
                  const std::vector<double>& mean, uint64_t seed) {
  const uint32_t m = uint32_t(mean.size());
  const uint32_t d = uint32_t(lambda.size());
  Data data{rows, m, std::vector<float>(rows * m)};
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  std::vector<double> x(m);
  for (uint64_t r = 0; r < rows; ++r) {
    x = mean;
    for (uint32_t i = 0; i < d; ++i) {
      const double a = std::sqrt(lambda[i]) * normal(rng);
      for (uint32_t j = 0; j < m; ++j) x[j] += a * basis[size_t(i) * m + j];
    }
    for (uint32_t j = 0; j < m; ++j) data.values[r * m + j] = float(x[j] + noise * normal(rng));
  }
  return data;
}

// The same with scores whose columns are exactly centred and orthogonal, so that the sample covariance
// is U diag(lambda) U^T itself (up to the float rounding of the stored values, about 1e-7 relative):
// equal lambdas give equal eigenvalues.
Data exact_spectrum_data(uint64_t rows, const std::vector<double>& basis, const std::vector<double>& lambda,
                         const std::vector<double>& mean, uint64_t seed) {
  const uint32_t m = uint32_t(mean.size());
  const uint32_t d = uint32_t(lambda.size());
  // Scores: d orthonormal vectors of length rows, orthogonal to the ones vector (so centred).
  std::vector<double> s = random_orthonormal(d + 1, uint32_t(rows), seed);
  {  // replace the first by the normalised ones vector and re-orthonormalise the rest against it
    std::vector<double> ones(rows, 1.0 / std::sqrt(double(rows)));
    std::copy(ones.begin(), ones.end(), s.begin());
    for (uint32_t i = 1; i <= d; ++i) {
      double* vi = &s[size_t(i) * rows];
      for (int pass = 0; pass < 2; ++pass)
        for (uint32_t p = 0; p < i; ++p) {
          const double* vp = &s[size_t(p) * rows];
          double h = 0.0;
          for (uint64_t r = 0; r < rows; ++r) h += vp[r] * vi[r];
          for (uint64_t r = 0; r < rows; ++r) vi[r] -= h * vp[r];
        }
      double norm = 0.0;
      for (uint64_t r = 0; r < rows; ++r) norm += vi[r] * vi[r];
      norm = std::sqrt(norm);
      for (uint64_t r = 0; r < rows; ++r) vi[r] /= norm;
    }
  }
  Data data{rows, m, std::vector<float>(rows * m)};
  std::vector<double> x(m);
  for (uint64_t r = 0; r < rows; ++r) {
    x = mean;
    for (uint32_t i = 0; i < d; ++i) {
      const double a = std::sqrt(lambda[i] * double(rows)) * s[size_t(i + 1) * rows + r];
      for (uint32_t j = 0; j < m; ++j) x[j] += a * basis[size_t(i) * m + j];
    }
    for (uint32_t j = 0; j < m; ++j) data.values[r * m + j] = float(x[j]);
  }
  return data;
}

std::vector<double> geometric(uint32_t count, double first, double ratio) {
  std::vector<double> v(count);
  for (uint32_t i = 0; i < count; ++i) v[i] = first * std::pow(ratio, double(i));
  return v;
}

double max_orthonormality_error(const PcaResult& pca) {
  const uint32_t m = pca.columns;
  double worst = 0.0;
  for (uint32_t i = 0; i < pca.components; ++i)
    for (uint32_t l = 0; l < pca.components; ++l) {
      double s = 0.0;
      for (uint32_t j = 0; j < m; ++j) s += pca.eigenvectors[size_t(i) * m + j] * pca.eigenvectors[size_t(l) * m + j];
      worst = std::max(worst, std::abs(s - (i == l ? 1.0 : 0.0)));
    }
  return worst;
}

bool all_finite(const PcaResult& pca) {
  auto finite = [](const std::vector<double>& v) {
    return std::all_of(v.begin(), v.end(), [](double e) { return std::isfinite(e); });
  };
  return finite(pca.mean) && finite(pca.eigenvectors) && finite(pca.eigenvalues) && finite(pca.explained_ratio) &&
         finite(pca.cumulative_ratio) && std::isfinite(pca.total_variance);
}

}  // namespace sgb::test
