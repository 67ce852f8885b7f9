// The PCA's data pass on the device (bake/device_pca.h) against the same products in double on
// the host, with sizes that are not multiples of the work-group size or the chunk.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "bake/device_pca.h"
#include "gpu_test_support.h"

namespace sgb {
namespace {

using test::GpuTest;

class DevicePcaTest : public GpuTest {};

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
  // the terms summed (float accumulation over columns or rows).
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
      ASSERT_NEAR(result.z[r * block + v], s, 1e-5 * m + 1e-7) << "z row " << r << " vector " << v;
    }
  for (uint32_t v = 0; v < block; ++v)
    for (uint32_t t = 0; t < columns; ++t) {
      double s = 0.0, m = 0.0;
      for (uint32_t r = 0; r < rows; ++r) {
        const double d = double(x[r * columns + t]) - mean[t];
        s += z[r * block + v] * d;
        m += (std::abs(z[r * block + v]) + 1e-5 * z_mag[r * block + v]) * std::abs(d);
      }
      ASSERT_NEAR(result.y[v * columns + t], s, 1e-5 * m + 1e-7) << "y vector " << v << " column " << t;
    }
  std::printf("device PCA product: %u rows x %u columns, block %u: project %.3f ms, accumulate %.3f ms\n", rows,
              columns, block, result.project_ms, result.accumulate_ms);
}

TEST_F(DevicePcaTest, InconsistentSizesAreErrors) {
  bake::DevicePcaProduct device(*context);
  std::vector<float> x(10), mean(5), q(4);
  EXPECT_THROW(device.run(x, mean, q, 2, 5, 2), Error);  // q should be 10
}

}  // namespace
}  // namespace sgb
