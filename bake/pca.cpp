// PCA by block power (subspace) iteration, streaming row batches; the steps are numbered as in pca.h.
#include "bake/pca.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <exception>
#include <numbers>
#include <numeric>
#include <thread>

#include <fmt/format.h>

#include "core/error.h"

namespace sgb::bake {
namespace {

using Clock = std::chrono::steady_clock;

double ms_since(Clock::time_point start) {
  return std::chrono::duration<double, std::milli>(Clock::now() - start).count();
}

uint32_t resolve_threads(uint32_t threads) {
  if (threads == 0) threads = std::max(1u, std::thread::hardware_concurrency());
  return std::min(threads, 256u);
}

// Runs body(begin, end) on `threads` contiguous parts of [0, count), the calling thread taking the
// first. Which part a thread gets changes nothing in the results: every output element is computed by
// exactly one body call, in a fixed order. The first exception (by part) is rethrown after the join.
template <class F>
void parallel_ranges(uint64_t count, uint32_t threads, uint64_t min_part, F&& body) {
  const uint64_t parts = std::max<uint64_t>(1, std::min<uint64_t>(threads, count / std::max<uint64_t>(1, min_part)));
  if (parts <= 1) {
    body(uint64_t{0}, count);
    return;
  }
  std::vector<std::exception_ptr> errors(parts);
  std::vector<std::thread> pool;
  auto run = [&](uint64_t part) {
    try {
      body(count * part / parts, count * (part + 1) / parts);
    } catch (...) {
      errors[part] = std::current_exception();
    }
  };
  for (uint64_t part = 1; part < parts; ++part) pool.emplace_back(run, part);
  run(0);
  for (auto& t : pool) t.join();
  for (auto& e : errors)
    if (e) std::rethrow_exception(e);
}

// ---------------------------------------------------------------------------------------------------
// Random start and replacement vectors.

// "lowbias32" (C. Wellons, hash-prospector): a 32-bit integer hash with low bias, 4 multiplies and
// shifts that GLSL computes identically.
constexpr uint32_t lowbias32(uint32_t x) {
  x ^= x >> 16;
  x *= 0x7feb352du;
  x ^= x >> 15;
  x *= 0x846ca68bu;
  x ^= x >> 16;
  return x;
}

// ---------------------------------------------------------------------------------------------------
// Batches: every visit goes through here, so a source that breaks its contract is named.

void visit_checked(const RowSource& source, uint64_t first, uint64_t count, const RowBatchFn& f) {
  const uint32_t m = source.columns();
  uint64_t next = first;
  source.visit(first, count, [&](const RowBatch& batch) {
    if (batch.first_row != next || batch.row_count == 0 || batch.row_count > first + count - next ||
        batch.values.size() != batch.row_count * m)
      throw Error(fmt::format("{}: visit(first {}, count {}) delivered rows [{}, {}) with {} values; expected a batch "
                              "starting at row {}, at most {} rows, {} values per row (the RowSource contract in "
                              "bake/pca.h)",
                              source.name(), first, count, batch.first_row, batch.first_row + batch.row_count,
                              batch.values.size(), next, first + count - next, m));
    next += batch.row_count;
    f(batch);
  });
  if (next != first + count)
    throw Error(fmt::format("{}: visit(first {}, count {}) stopped after row {}; it must deliver every row asked for",
                            source.name(), first, count, next));
}

// Visits all rows in batches of at most batch_rows.
void visit_all(const RowSource& source, uint64_t batch_rows, const RowBatchFn& f) {
  const uint64_t n = source.rows();
  for (uint64_t first = 0; first < n; first += batch_rows)
    visit_checked(source, first, std::min(batch_rows, n - first), f);
}

// ---------------------------------------------------------------------------------------------------
// The two heavy products of step 3a, on one batch. Plainly:
//     Z[r][i] = sum_{j in order} (x_rj - mean_j) Q[i][j]          (scores_rows)
//     Y[i][j] = Y[i][j] + sum_{r in order} Z[r][i] (x_rj - mean_j)  (accumulate_columns)
// The loops are blocked into 4 x 4 register tiles, with 4 independent output elements per vector
// operation; no sum is ever split or reordered, so the tiles, the threads and the batch size change
// nothing in the result, nor does the instruction set (there is no fused multiply-add: see the clones).

// Four doubles (GCC/Clang vector extension): two SSE2 operations, or one AVX2 operation in the avx2 clones.
typedef double Double4 __attribute__((vector_size(32)));

#define SGB_LOAD4(v, p) std::memcpy(&(v), (p), sizeof(Double4))
#define SGB_STORE4(p, v) std::memcpy((p), &(v), sizeof(Double4))

// Multi-versioned for AVX2 where the CPU has it (ifunc dispatch); neither version contracts a * b + c
// into an FMA (no "fma" target), so both round identically, element by element.
#if defined(__x86_64__) && defined(__GNUC__)
#define SGB_KERNEL_CLONES __attribute__((target_clones("avx2", "default")))
#else
#define SGB_KERNEL_CLONES
#endif

constexpr uint32_t kTile = 4;            // rows (Z) or columns (Y) per tile, and block vectors per tile
constexpr uint32_t kChunkColumns = 512;  // Z: columns per chunk, so that a chunk of the panel stays in L2

uint32_t round_up4(uint32_t v) { return (v + kTile - 1) / kTile * kTile; }

// The block in the kernels' layout: vectors padded to a multiple of 4 with zero vectors (their lanes
// compute zeros that are never read) and interleaved in groups of 4, panel[g][j][l] = vector 4g + l,
// entry j, so that the inner loop reads memory in order.
struct Panel {
  uint32_t b = 0, b_pad = 0, m = 0;
  std::vector<double> values;  // b_pad / 4 groups x m x 4
};

Panel make_panel(const std::vector<double>& vectors, uint32_t b, uint32_t m) {
  Panel p{b, round_up4(b), m, {}};
  p.values.assign(size_t(p.b_pad) * m, 0.0);
  for (uint32_t i = 0; i < b; ++i)
    for (uint32_t j = 0; j < m; ++j)
      p.values[(size_t(i / kTile) * m + j) * kTile + i % kTile] = vectors[size_t(i) * m + j];
  return p;
}

// Z (rows x b_pad, row-major) for batch rows [r0, r1): x is the batch (row-major, m columns). The columns
// are visited in chunks; a tile's partial sums wait in Z between chunks and continue in order.
SGB_KERNEL_CLONES
void scores_rows(const float* x, uint64_t r0, uint64_t r1, const double* mean, const Panel& q, double* z) {
  const uint32_t m = q.m, b_pad = q.b_pad;
  double d[kTile][kChunkColumns];  // the tile's rows, centred, in double (zero past the last row)
  for (uint32_t jc = 0; jc < m; jc += kChunkColumns) {
    const uint32_t jn = std::min(kChunkColumns, m - jc);
    for (uint64_t r = r0; r < r1; r += kTile) {
      const uint32_t rt = uint32_t(std::min<uint64_t>(kTile, r1 - r));
      for (uint32_t t = 0; t < kTile; ++t)
        for (uint32_t j = 0; j < jn; ++j) d[t][j] = t < rt ? double(x[(r + t) * m + jc + j]) - mean[jc + j] : 0.0;
      for (uint32_t g = 0; g < b_pad / kTile; ++g) {
        const double* panel = &q.values[(size_t(g) * m + jc) * kTile];
        Double4 a0 = {}, a1 = {}, a2 = {}, a3 = {};  // rows r..r+3, vectors 4g..4g+3
        double* zt = z + r * b_pad + size_t(g) * kTile;
        if (jc > 0) {
          SGB_LOAD4(a0, zt);
          if (rt > 1) SGB_LOAD4(a1, zt + b_pad);
          if (rt > 2) SGB_LOAD4(a2, zt + 2 * b_pad);
          if (rt > 3) SGB_LOAD4(a3, zt + 3 * b_pad);
        }
        for (uint32_t j = 0; j < jn; ++j) {
          Double4 qv;
          SGB_LOAD4(qv, panel + size_t(j) * kTile);
          a0 += d[0][j] * qv;
          a1 += d[1][j] * qv;
          a2 += d[2][j] * qv;
          a3 += d[3][j] * qv;
        }
        SGB_STORE4(zt, a0);
        if (rt > 1) SGB_STORE4(zt + b_pad, a1);
        if (rt > 2) SGB_STORE4(zt + 2 * b_pad, a2);
        if (rt > 3) SGB_STORE4(zt + 3 * b_pad, a3);
      }
    }
  }
}

// Y (b_pad x m_pad, row-major) += Z^T (X - mean) for the columns [j0, j1) (multiples of 4 in m_pad),
// rows in order. With variance (m entries), also variance[j] += sum_r (x_rj - mean_j)^2.
SGB_KERNEL_CLONES
void accumulate_columns(const float* x, uint64_t rows, uint32_t m, uint32_t j0, uint32_t j1, const double* mean,
                        const double* z, uint32_t b_pad, double* y, uint32_t m_pad, double* variance) {
  std::vector<double> d(rows * kTile);  // the tile's columns, centred: d[r][c] (zero past the last column)
  for (uint32_t j = j0; j < j1; j += kTile) {
    const uint32_t jt = std::min(kTile, m - j);
    for (uint64_t r = 0; r < rows; ++r)
      for (uint32_t c = 0; c < kTile; ++c) d[r * kTile + c] = c < jt ? double(x[r * m + j + c]) - mean[j + c] : 0.0;
    if (variance)
      for (uint64_t r = 0; r < rows; ++r)
        for (uint32_t c = 0; c < jt; ++c) variance[j + c] += d[r * kTile + c] * d[r * kTile + c];
    for (uint32_t i = 0; i < b_pad; i += kTile) {
      double* yt = y + size_t(i) * m_pad + j;  // vectors i..i+3, columns j..j+3
      Double4 a0, a1, a2, a3;
      SGB_LOAD4(a0, yt);
      SGB_LOAD4(a1, yt + m_pad);
      SGB_LOAD4(a2, yt + 2 * m_pad);
      SGB_LOAD4(a3, yt + 3 * m_pad);
      for (uint64_t r = 0; r < rows; ++r) {
        Double4 dv;
        SGB_LOAD4(dv, &d[r * kTile]);
        const double* zr = z + r * b_pad + i;
        a0 += zr[0] * dv;
        a1 += zr[1] * dv;
        a2 += zr[2] * dv;
        a3 += zr[3] * dv;
      }
      SGB_STORE4(yt, a0);
      SGB_STORE4(yt + m_pad, a1);
      SGB_STORE4(yt + 2 * m_pad, a2);
      SGB_STORE4(yt + 3 * m_pad, a3);
    }
  }
}

#undef SGB_LOAD4
#undef SGB_STORE4

// Column ranges for the column-split products: whole tiles of [0, m_pad).
template <class F>
void parallel_columns(uint32_t m, uint32_t threads, F&& body) {
  const uint64_t tiles = round_up4(m) / kTile;
  parallel_ranges(tiles, threads, 8,
                  [&](uint64_t t0, uint64_t t1) { body(uint32_t(t0 * kTile), uint32_t(t1 * kTile)); });
}

// Row ranges for the row-split products: whole row tiles.
template <class F>
void parallel_rows(uint64_t rows, uint32_t threads, F&& body) {
  const uint64_t tiles = (rows + kTile - 1) / kTile;
  parallel_ranges(tiles, threads, 4, [&](uint64_t t0, uint64_t t1) { body(t0 * kTile, std::min(rows, t1 * kTile)); });
}

// ---------------------------------------------------------------------------------------------------
// Small dense helpers (b x b and b x columns; single-threaded, fixed order).

double dot(const double* a, const double* b, uint32_t n) {
  double s = 0.0;
  for (uint32_t j = 0; j < n; ++j) s += a[j] * b[j];
  return s;
}

// out (rows_a x m) = coefficients (rows_a x rows_v) times vectors (rows_v x m).
std::vector<double> combine(const std::vector<double>& coefficients, uint32_t rows_a,
                            const std::vector<double>& vectors, uint32_t rows_v, uint32_t m) {
  std::vector<double> out(size_t(rows_a) * m, 0.0);
  for (uint32_t a = 0; a < rows_a; ++a)
    for (uint32_t v = 0; v < rows_v; ++v) {
      const double c = coefficients[size_t(a) * rows_v + v];
      const double* src = &vectors[size_t(v) * m];
      double* dst = &out[size_t(a) * m];
      for (uint32_t j = 0; j < m; ++j) dst[j] += c * src[j];
    }
  return out;
}

// Step 3f: orthonormalises the b rows of v (b x m) in place by modified Gram-Schmidt, two passes per
// vector ("twice is enough": Giraud, Langou and Rozloznik 2005). A vector that vanishes after the
// projections (its norm fell below 1e-10 of what it was, or below 1e-14 of the block's largest, or to
// zero) carries no direction the block lacks: it is replaced by pca_start_value(seed, stream, i + b (a + 1), .)
// for attempts a = 0, 1, ... and orthonormalised the same way. Returns the number of replacements.
uint32_t orthonormalise(std::vector<double>& v, uint32_t b, uint32_t m, uint32_t seed, uint32_t stream) {
  double scale = 0.0;
  for (uint32_t i = 0; i < b; ++i) scale = std::max(scale, std::sqrt(dot(&v[size_t(i) * m], &v[size_t(i) * m], m)));
  uint32_t replaced = 0;
  for (uint32_t i = 0; i < b; ++i) {
    double* vi = &v[size_t(i) * m];
    bool fresh = false;
    for (uint32_t attempt = 0;; ++attempt) {
      const double norm_before = std::sqrt(dot(vi, vi, m));
      for (int pass = 0; pass < 2; ++pass)
        for (uint32_t p = 0; p < i; ++p) {
          const double* vp = &v[size_t(p) * m];
          const double h = dot(vp, vi, m);
          for (uint32_t j = 0; j < m; ++j) vi[j] -= h * vp[j];
        }
      const double norm_after = std::sqrt(dot(vi, vi, m));
      const bool vanished = !(norm_after > 1e-10 * norm_before) || (!fresh && !(norm_after > 1e-14 * scale));
      if (!vanished) {
        const double inv = 1.0 / norm_after;
        for (uint32_t j = 0; j < m; ++j) vi[j] *= inv;
        break;
      }
      if (attempt == 8)
        throw Error(fmt::format("PCA: cannot orthonormalise block vector {} of {} in {} dimensions (8 random "
                                "replacements vanished); this is a bug",
                                i, b, m));
      for (uint32_t j = 0; j < m; ++j) vi[j] = pca_start_value(seed, stream, i + b * (attempt + 1), j);
      fresh = true;
      ++replaced;
    }
  }
  return replaced;
}

// The sign convention: the entry of largest magnitude (the first such) is positive.
void canonical_signs(std::vector<double>& vectors, uint32_t count, uint32_t m) {
  for (uint32_t i = 0; i < count; ++i) {
    double* v = &vectors[size_t(i) * m];
    uint32_t arg = 0;
    for (uint32_t j = 1; j < m; ++j)
      if (std::abs(v[j]) > std::abs(v[arg])) arg = j;
    if (v[arg] < 0.0)
      for (uint32_t j = 0; j < m; ++j) v[j] = -v[j];
  }
}

// ---------------------------------------------------------------------------------------------------
// Shared parts of both methods.

void check_source(const RowSource& source, std::vector<std::string>& problems) {
  if (source.rows() == 0) problems.push_back("the source has no rows");
  if (source.columns() == 0) problems.push_back("the source has no columns");
}

void check_components(uint32_t components, uint32_t columns, std::vector<std::string>& problems) {
  if (components == 0) problems.push_back("components is 0; ask for at least 1");
  if (columns > 0 && components > columns)
    problems.push_back(fmt::format("components ({}) exceeds the columns ({}): rows of {} values have at most {} "
                                   "principal directions; ask for at most {}",
                                   components, columns, columns, columns, columns));
}

[[noreturn]] void throw_problems(const RowSource& source, const std::vector<std::string>& problems) {
  std::string text = fmt::format("PCA of {} ({} rows x {} columns):", source.name(), source.rows(), source.columns());
  for (const auto& p : problems) text += "\n  - " + p;
  throw InputError(text);
}

// Step 1: the mean, summed in double over rows in order (columns split across threads). A non-finite
// value makes its column's sum non-finite (finite floats cannot overflow a double sum); the first such
// value is then found and named.
std::vector<double> mean_pass(const RowSource& source, uint32_t threads, uint64_t batch_rows) {
  const uint32_t m = source.columns();
  const uint64_t n = source.rows();
  std::vector<double> sum(m, 0.0);
  visit_all(source, batch_rows, [&](const RowBatch& batch) {
    const float* x = batch.values.data();
    parallel_columns(m, threads, [&](uint32_t j0, uint32_t j1) {
      j1 = std::min(j1, m);
      for (uint64_t r = 0; r < batch.row_count; ++r)
        for (uint32_t j = j0; j < j1; ++j) sum[j] += double(x[r * m + j]);
    });
  });
  if (!std::all_of(sum.begin(), sum.end(), [](double s) { return std::isfinite(s); }))
    throw_if_not_finite(source, batch_rows);
  for (double& s : sum) s /= double(n);
  return sum;
}

}  // namespace

void finish_pca_result(PcaResult& result) {
  for (double& e : result.eigenvalues) e = std::max(0.0, e);
  canonical_signs(result.eigenvectors, result.components, result.columns);
  result.explained_ratio.assign(result.components, 0.0);
  result.cumulative_ratio.assign(result.components, 0.0);
  double cumulative = 0.0;
  for (uint32_t i = 0; i < result.components; ++i) {
    result.explained_ratio[i] = result.total_variance > 0.0 ? result.eigenvalues[i] / result.total_variance : 0.0;
    cumulative += result.explained_ratio[i];
    result.cumulative_ratio[i] = cumulative;
  }
}

std::optional<double> pca_boundary_gap(std::span<const double> values, uint32_t k) {
  if (values.size() <= k) return std::nullopt;
  const double top = values[k - 1];
  return top > 0.0 ? std::optional<double>((top - std::max(0.0, values[k])) / top) : std::optional<double>(0.0);
}

void throw_if_not_finite(const RowSource& source, uint64_t batch_rows) {
  const uint32_t m = source.columns();
  visit_all(source, batch_rows, [&](const RowBatch& batch) {
    for (uint64_t r = 0; r < batch.row_count; ++r)
      for (uint32_t j = 0; j < m; ++j)
        if (!std::isfinite(batch.values[r * m + j]))
          throw InputError(fmt::format("PCA of {}: row {} column {} is {}; every value must be finite (store a "
                                       "miss as a bounded value, METHOD.md 3.3)",
                                       source.name(), batch.first_row + r, j, batch.values[r * m + j]));
  });
}

void visit_all_rows(const RowSource& source, uint64_t batch_rows, const RowBatchFn& f) {
  visit_all(source, batch_rows, f);
}

// ---------------------------------------------------------------------------------------------------
// Sources.

MatrixRowSource::MatrixRowSource(uint64_t rows, uint32_t columns, std::span<const float> values, std::string name)
    : rows_(rows), columns_(columns), values_(values), name_(std::move(name)) {
  if (values.size() != rows * columns)
    throw InputError(fmt::format("{}: {} values for {} rows x {} columns; expected {}", name_, values.size(), rows,
                                 columns, rows * columns));
}

void MatrixRowSource::visit(uint64_t first, uint64_t count, const RowBatchFn& f) const {
  if (first > rows_ || count > rows_ - first)
    throw Error(fmt::format("{}: rows [{}, {}) asked for, the matrix has {}", name_, first, first + count, rows_));
  if (count > 0) f(RowBatch{first, count, values_.subspan(first * columns_, count * columns_)});
}

GeneratedRowSource::GeneratedRowSource(uint64_t rows, uint32_t columns, Generator generate, uint64_t max_batch_rows,
                                       std::string name)
    : rows_(rows),
      columns_(columns),
      generate_(std::move(generate)),
      max_batch_rows_(std::max<uint64_t>(1, max_batch_rows)),
      name_(std::move(name)) {}

void GeneratedRowSource::visit(uint64_t first, uint64_t count, const RowBatchFn& f) const {
  if (first > rows_ || count > rows_ - first)
    throw Error(fmt::format("{}: rows [{}, {}) asked for, the source has {}", name_, first, first + count, rows_));
  for (uint64_t done = 0; done < count;) {
    const uint64_t n = std::min(max_batch_rows_, count - done);
    buffer_.resize(n * columns_);
    for (uint64_t r = 0; r < n; ++r)
      generate_(first + done + r, std::span<float>(buffer_).subspan(r * columns_, columns_));
    f(RowBatch{first + done, n, std::span<const float>(buffer_.data(), n * columns_)});
    done += n;
  }
}

// ---------------------------------------------------------------------------------------------------
// Dense helpers exposed for tests and for the shader port.

double pca_start_value(uint32_t seed, uint32_t stream, uint32_t vector, uint32_t column) {
  const uint32_t h = lowbias32(column + lowbias32(vector + lowbias32(stream + lowbias32(seed))));
  return double(h >> 8) * (1.0 / 8388608.0) - 1.0;  // 24 bits: k / 2^23 - 1 in [-1, 1)
}

std::vector<double> symmetric_eigen(std::span<const double> matrix, uint32_t n, std::vector<double>& vectors) {
  std::vector<double> a(matrix.begin(), matrix.end());
  std::vector<double> v(size_t(n) * n, 0.0);  // columns are eigenvectors while rotating
  for (uint32_t i = 0; i < n; ++i) v[size_t(i) * n + i] = 1.0;
  auto A = [&](uint32_t r, uint32_t c) -> double& { return a[size_t(r) * n + c]; };
  bool done = false;
  for (int sweep = 1; sweep <= 100 && !done; ++sweep) {
    double off = 0.0;
    for (uint32_t p = 0; p < n; ++p)
      for (uint32_t q = p + 1; q < n; ++q) off += std::abs(A(p, q));
    if (off == 0.0) {
      done = true;
      break;
    }
    for (uint32_t p = 0; p < n; ++p)
      for (uint32_t q = p + 1; q < n; ++q) {
        const double apq = A(p, q);
        if (apq == 0.0) continue;
        // After a few sweeps an entry too small to change either diagonal entry is dropped (Numerical
        // Recipes' jacobi): rotating it would only stir rounding.
        const double g = 100.0 * std::abs(apq);
        if (sweep > 4 && std::abs(A(p, p)) + g == std::abs(A(p, p)) && std::abs(A(q, q)) + g == std::abs(A(q, q))) {
          A(p, q) = A(q, p) = 0.0;
          continue;
        }
        // The rotation that zeroes a_pq: t = tan(phi), the smaller root of t^2 + 2 theta t - 1 = 0.
        const double theta = (A(q, q) - A(p, p)) / (2.0 * apq);
        double t = 1.0 / (std::abs(theta) + std::sqrt(theta * theta + 1.0));
        if (std::abs(theta) > 1e150) t = 0.5 / std::abs(theta);  // theta^2 would overflow
        if (theta < 0.0) t = -t;
        const double c = 1.0 / std::sqrt(t * t + 1.0), s = t * c;
        for (uint32_t r = 0; r < n; ++r) {
          if (r == p || r == q) continue;
          const double arp = A(r, p), arq = A(r, q);
          A(r, p) = A(p, r) = c * arp - s * arq;
          A(r, q) = A(q, r) = s * arp + c * arq;
        }
        A(p, p) -= t * apq;
        A(q, q) += t * apq;
        A(p, q) = A(q, p) = 0.0;
        for (uint32_t r = 0; r < n; ++r) {
          const double vrp = v[size_t(r) * n + p], vrq = v[size_t(r) * n + q];
          v[size_t(r) * n + p] = c * vrp - s * vrq;
          v[size_t(r) * n + q] = s * vrp + c * vrq;
        }
      }
  }
  if (!done) {  // the last sweep may have zeroed everything
    double off = 0.0;
    for (uint32_t p = 0; p < n; ++p)
      for (uint32_t q = p + 1; q < n; ++q) off += std::abs(A(p, q));
    if (off != 0.0)
      throw Error(fmt::format("symmetric_eigen: cyclic Jacobi on a {}x{} matrix did not converge in 100 sweeps "
                              "(off-diagonal sum {}); is the matrix finite and symmetric?",
                              n, n, off));
  }
  // Sort descending; ties keep their order (stable), so the result is deterministic.
  std::vector<uint32_t> order(n);
  std::iota(order.begin(), order.end(), 0u);
  std::stable_sort(order.begin(), order.end(), [&](uint32_t x, uint32_t y) { return A(x, x) > A(y, y); });
  std::vector<double> values(n);
  vectors.assign(size_t(n) * n, 0.0);
  for (uint32_t i = 0; i < n; ++i) {
    values[i] = A(order[i], order[i]);
    for (uint32_t r = 0; r < n; ++r) vectors[size_t(i) * n + r] = v[size_t(r) * n + order[i]];
  }
  return values;
}

double subspace_angle(std::span<const double> a, uint32_t a_count, std::span<const double> b, uint32_t b_count,
                      uint32_t columns) {
  if (a_count == 0) return 0.0;
  if (b_count < a_count || a.size() < size_t(a_count) * columns || b.size() < size_t(b_count) * columns)
    throw Error(fmt::format("subspace_angle: {} vectors against {} in {} columns (spans of {} and {} values); "
                            "needs a_count <= b_count and full spans",
                            a_count, b_count, columns, a.size(), b.size()));
  // R = a - (a b^T) b; sin^2 of the largest angle is the largest eigenvalue of R R^T.
  std::vector<double> r(a.begin(), a.begin() + size_t(a_count) * columns);
  for (int pass = 0; pass < 2; ++pass)  // twice, as in Gram-Schmidt, so that R is accurate when tiny
    for (uint32_t i = 0; i < a_count; ++i)
      for (uint32_t p = 0; p < b_count; ++p) {
        const double h = dot(&b[size_t(p) * columns], &r[size_t(i) * columns], columns);
        for (uint32_t j = 0; j < columns; ++j) r[size_t(i) * columns + j] -= h * b[size_t(p) * columns + j];
      }
  std::vector<double> g(size_t(a_count) * a_count);
  for (uint32_t i = 0; i < a_count; ++i)
    for (uint32_t l = 0; l < a_count; ++l)
      g[size_t(i) * a_count + l] = dot(&r[size_t(i) * columns], &r[size_t(l) * columns], columns);
  std::vector<double> unused;
  const double sin2 = std::max(0.0, symmetric_eigen(g, a_count, unused)[0]);
  return std::asin(std::min(1.0, std::sqrt(sin2)));
}

std::vector<float> to_float32(std::span<const double> values) {
  return std::vector<float>(values.begin(), values.end());
}

void check_pca_options(const RowSource& source, const PcaOptions& options) {
  const uint32_t k = options.components;
  std::vector<std::string> problems;
  check_source(source, problems);
  check_components(k, source.columns(), problems);
  if (options.max_iterations == 0) problems.push_back("max_iterations is 0; at least 1 data pass is needed");
  if (!(options.eigenvalue_tolerance >= 0.0))
    problems.push_back(
        fmt::format("eigenvalue_tolerance is {}; expected a number >= 0", options.eigenvalue_tolerance));
  if (!(options.angle_tolerance_rad >= 0.0))
    problems.push_back(fmt::format("angle_tolerance_rad is {}; expected a number >= 0", options.angle_tolerance_rad));
  if (!(options.zero_eigenvalue_ratio >= 0.0 && options.zero_eigenvalue_ratio < 1.0))
    problems.push_back(fmt::format("zero_eigenvalue_ratio is {}; expected [0, 1)", options.zero_eigenvalue_ratio));
  if (options.batch_rows == 0) problems.push_back("batch_rows is 0; expected at least 1");
  if (!problems.empty()) throw_problems(source, problems);
}

// ---------------------------------------------------------------------------------------------------
// The block power iteration.

PcaResult pca_power_iteration(const RowSource& source, const PcaOptions& options) {
  const auto start = Clock::now();
  const uint64_t n = source.rows();
  const uint32_t m = source.columns();
  const uint32_t k = options.components;
  check_pca_options(source, options);
  const uint32_t threads = resolve_threads(options.threads);
  const uint32_t b = uint32_t(std::min<uint64_t>(uint64_t(k) + options.oversampling, m));
  const double inv_n = 1.0 / double(n);

  PcaResult result;
  result.rows = n;
  result.columns = m;
  result.components = k;
  result.block = b;

  // 1. Mean pass.
  result.mean = mean_pass(source, threads, options.batch_rows);
  result.mean_ms = ms_since(start);

  // 2. Start block: Q (b x m), entries from stream 0, orthonormalised.
  std::vector<double> q(size_t(b) * m);
  for (uint32_t i = 0; i < b; ++i)
    for (uint32_t j = 0; j < m; ++j) q[size_t(i) * m + j] = pca_start_value(options.seed, 0, i, j);
  orthonormalise(q, b, m, options.seed, 0);

  std::vector<double> u_prev;        // the previous iteration's Ritz vectors (b x m)
  std::vector<double> theta_prev;    // and values
  uint32_t nonzero_prev = 0;
  std::vector<double> variance(m, 0.0);
  std::vector<double> z;
  for (uint32_t it = 1;; ++it) {
    PcaIteration log;
    log.iteration = it;

    // 3a. Data pass: Y = sum over batches of Z^T Xc with Z = Xc Q^T (and, on the first pass, the variance).
    const auto pass_start = Clock::now();
    const Panel panel = make_panel(q, b, m);
    const uint32_t m_pad = round_up4(m);
    std::vector<double> y_pad(size_t(panel.b_pad) * m_pad, 0.0);
    const bool first_pass = it == 1;
    visit_all(source, options.batch_rows, [&](const RowBatch& batch) {
      const float* x = batch.values.data();
      z.resize(batch.row_count * panel.b_pad);
      parallel_rows(batch.row_count, threads, [&](uint64_t r0, uint64_t r1) {
        scores_rows(x, r0, r1, result.mean.data(), panel, z.data());
      });
      parallel_columns(m, threads, [&](uint32_t j0, uint32_t j1) {
        accumulate_columns(x, batch.row_count, m, j0, j1, result.mean.data(), z.data(), panel.b_pad, y_pad.data(),
                           m_pad, first_pass ? variance.data() : nullptr);
      });
    });
    std::vector<double> y(size_t(b) * m);
    for (uint32_t i = 0; i < b; ++i) std::copy_n(&y_pad[size_t(i) * m_pad], m, &y[size_t(i) * m]);
    if (first_pass) {
      double total = 0.0;
      for (double v : variance) total += v;
      result.total_variance = total * inv_n;
    }
    log.pass_ms = ms_since(pass_start);
    const auto small_start = Clock::now();

    // 3b. Y = C Q^T (b x m); H = Q C Q^T (b x b), symmetrised.
    for (double& e : y) e *= inv_n;
    std::vector<double> h(size_t(b) * b);
    for (uint32_t i = 0; i < b; ++i)
      for (uint32_t l = 0; l < b; ++l) h[size_t(i) * b + l] = dot(&q[size_t(i) * m], &y[size_t(l) * m], m);
    for (uint32_t i = 0; i < b; ++i)
      for (uint32_t l = i + 1; l < b; ++l) {
        const double s = 0.5 * (h[size_t(i) * b + l] + h[size_t(l) * b + i]);
        h[size_t(i) * b + l] = h[size_t(l) * b + i] = s;
      }

    // 3c. Rayleigh-Ritz: H = V diag(theta) V^T, descending; U = V^T Q, CU = V^T Y.
    std::vector<double> v;
    const std::vector<double> theta = symmetric_eigen(h, b, v);
    std::vector<double> u = combine(v, b, q, b, m);
    std::vector<double> cu = combine(v, b, y, b, m);

    // 3d. Convergence over the top-k Ritz pairs that are not numerically zero.
    uint32_t nonzero = 0;
    if (theta[0] > 0.0)
      while (nonzero < k && theta[nonzero] > options.zero_eigenvalue_ratio * theta[0]) ++nonzero;
    log.nonzero_components = nonzero;
    bool converged = false;
    if (it > 1) {
      double change = 0.0;
      for (uint32_t i = 0; i < nonzero; ++i)
        change = std::max(change, std::abs(theta[i] - theta_prev[i]) / theta[i]);
      double angle = std::numbers::pi / 2;  // the numerical rank changed: the subspaces are not comparable
      if (nonzero == nonzero_prev) angle = nonzero > 0 ? subspace_angle(u, nonzero, u_prev, nonzero, m) : 0.0;
      log.eigenvalue_change = change;
      log.angle_rad = angle;
      converged = nonzero == nonzero_prev && change <= options.eigenvalue_tolerance &&
                  angle <= options.angle_tolerance_rad;
    }

    // 3e. Stop: the output is the Ritz pairs of this pass.
    if (converged || it >= options.max_iterations) {
      log.small_ms = ms_since(small_start);
      result.history.push_back(log);
      result.iterations = it;
      result.converged = converged;
      result.stop = converged ? PcaStop::Converged : PcaStop::MaxIterations;
      result.eigenvalues.assign(theta.begin(), theta.begin() + k);
      result.eigenvectors.assign(u.begin(), u.begin() + size_t(k) * m);
      result.boundary_gap = pca_boundary_gap(theta, k);
      break;
    }

    // 3f. Next block: Q = orthonormalise(CU), replacements from stream it.
    orthonormalise(cu, b, m, options.seed, it);
    q = std::move(cu);
    u_prev = std::move(u);
    theta_prev = theta;
    nonzero_prev = nonzero;
    log.small_ms = ms_since(small_start);
    result.history.push_back(log);
  }
  finish_pca_result(result);
  result.total_ms = ms_since(start);
  return result;
}

// ---------------------------------------------------------------------------------------------------
// The exact reference.

PcaResult exact_pca_dense(const RowSource& source, uint32_t components, uint32_t threads) {
  constexpr uint32_t kMaxColumns = 1024;
  const auto start = Clock::now();
  const uint64_t n = source.rows();
  const uint32_t m = source.columns();
  {
    std::vector<std::string> problems;
    check_source(source, problems);
    check_components(components, m, problems);
    if (m > kMaxColumns)
      problems.push_back(fmt::format("exact_pca_dense forms the {}^2 covariance and diagonalises it by Jacobi, meant "
                                     "for at most {} columns; use pca_power_iteration",
                                     m, kMaxColumns));
    if (!problems.empty()) throw_problems(source, problems);
  }
  threads = resolve_threads(threads);
  constexpr uint64_t kBatchRows = 256;
  PcaResult result;
  result.rows = n;
  result.columns = m;
  result.components = components;
  result.block = m;
  result.mean = mean_pass(source, threads, kBatchRows);
  result.mean_ms = ms_since(start);

  // C = (1/n) sum_r (x_r - mean)(x_r - mean)^T, upper triangle, rows of C split across threads.
  std::vector<double> c(size_t(m) * m, 0.0);
  std::vector<double> d;
  visit_all(source, kBatchRows, [&](const RowBatch& batch) {
    d.resize(batch.row_count * m);
    for (uint64_t r = 0; r < batch.row_count; ++r)
      for (uint32_t j = 0; j < m; ++j) d[r * m + j] = double(batch.values[r * m + j]) - result.mean[j];
    parallel_ranges(m, threads, 8, [&](uint64_t a0, uint64_t a1) {
      for (uint64_t r = 0; r < batch.row_count; ++r) {
        const double* dr = &d[r * m];
        for (uint64_t a = a0; a < a1; ++a) {
          const double da = dr[a];
          double* ca = &c[a * m];
          for (uint32_t l = uint32_t(a); l < m; ++l) ca[l] += da * dr[l];
        }
      }
    });
  });
  for (uint32_t a = 0; a < m; ++a)
    for (uint32_t l = a; l < m; ++l) {
      c[size_t(a) * m + l] /= double(n);
      c[size_t(l) * m + a] = c[size_t(a) * m + l];
    }
  double trace = 0.0;
  for (uint32_t a = 0; a < m; ++a) trace += c[size_t(a) * m + a];
  result.total_variance = trace;

  std::vector<double> vectors;
  const std::vector<double> values = symmetric_eigen(c, m, vectors);
  result.eigenvalues.assign(values.begin(), values.begin() + components);
  result.eigenvectors.assign(vectors.begin(), vectors.begin() + size_t(components) * m);
  result.boundary_gap = pca_boundary_gap(values, components);
  result.converged = true;
  result.stop = PcaStop::Converged;
  finish_pca_result(result);
  result.total_ms = ms_since(start);
  return result;
}

// ---------------------------------------------------------------------------------------------------
// Coefficients, reconstruction, choosing N_D.

void project_rows(const PcaResult& pca, const RowSource& source, const CoefficientFn& f, uint32_t components,
                  uint32_t threads, uint64_t batch_rows) {
  if (components == 0) components = pca.components;
  if (source.columns() != pca.columns || components > pca.components || batch_rows == 0)
    throw InputError(fmt::format("project_rows: {} has {} columns, the PCA {}; {} components asked for, the PCA has "
                                 "{}; batch_rows {} (expected equal columns, at most {} components, batch_rows >= 1)",
                                 source.name(), source.columns(), pca.columns, components, pca.components, batch_rows,
                                 pca.components));
  threads = resolve_threads(threads);
  const uint32_t m = pca.columns;
  // c_r = E (x_r - mean): the scores product of step 3a with the eigenvectors as the block.
  const Panel panel =
      make_panel(std::vector<double>(pca.eigenvectors.begin(), pca.eigenvectors.begin() + size_t(components) * m),
                 components, m);
  std::vector<double> z, coefficients;
  visit_all(source, batch_rows, [&](const RowBatch& batch) {
    z.resize(batch.row_count * panel.b_pad);
    parallel_rows(batch.row_count, threads, [&](uint64_t r0, uint64_t r1) {
      scores_rows(batch.values.data(), r0, r1, pca.mean.data(), panel, z.data());
    });
    coefficients.resize(batch.row_count * components);
    for (uint64_t r = 0; r < batch.row_count; ++r)
      std::copy_n(&z[r * panel.b_pad], components, &coefficients[r * components]);
    f(batch.first_row, batch.row_count, coefficients);
  });
}

std::vector<double> project_rows(const PcaResult& pca, const RowSource& source, uint32_t components, uint32_t threads) {
  if (components == 0) components = pca.components;
  std::vector<double> all(source.rows() * components);
  project_rows(
      pca, source,
      [&](uint64_t first, uint64_t count, std::span<const double> c) {
        std::copy(c.begin(), c.begin() + count * components, all.begin() + first * components);
      },
      components, threads);
  return all;
}

void reconstruct_row(const PcaResult& pca, std::span<const double> coefficients, std::span<double> out) {
  if (coefficients.size() > pca.components || out.size() != pca.columns)
    throw InputError(fmt::format("reconstruct_row: {} coefficients (at most {}) into {} values (expected {})",
                                 coefficients.size(), pca.components, out.size(), pca.columns));
  const uint32_t m = pca.columns;
  std::copy(pca.mean.begin(), pca.mean.end(), out.begin());
  for (size_t i = 0; i < coefficients.size(); ++i)
    for (uint32_t j = 0; j < m; ++j) out[j] += coefficients[i] * pca.eigenvectors[i * m + j];
}

double residual_variance(const PcaResult& pca, uint32_t components) {
  if (components > pca.components)
    throw InputError(fmt::format("residual_variance: {} components asked for, the PCA has {}", components,
                                 pca.components));
  double explained = 0.0;
  for (uint32_t i = 0; i < components; ++i) explained += pca.eigenvalues[i];
  return std::max(0.0, pca.total_variance - explained);
}

double residual_variance_ratio(const PcaResult& pca, uint32_t components) {
  const double residual = residual_variance(pca, components);
  return pca.total_variance > 0.0 ? residual / pca.total_variance : 0.0;
}

std::optional<uint32_t> components_for_residual(const PcaResult& pca, double max_ratio) {
  for (uint32_t used = 0; used <= pca.components; ++used)
    if (residual_variance_ratio(pca, used) <= max_ratio) return used;
  return std::nullopt;
}

}  // namespace sgb::bake
