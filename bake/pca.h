#pragma once
// PCA of the per-vertex distance maps (METHOD.md sections 1 and 3.6; paper eq. 3):
//
//     D_x(w) ~ mean(w) + sum_{j=1..N_D} E_j(w) c_{x,j}
//
// by block power (subspace) iteration with Rayleigh-Ritz, streaming the data in row batches so that
// the rows x columns matrix (39k x 16,384 floats = 2.4 GiB at paper size) and the columns^2
// covariance are never held in memory. Rows are vertices, columns are map texels.
//
// This host version works in double precision. It is the CPU baseline and the reference that the
// compute-shader version is tested against: pca_power_iteration() in pca.cpp is written as the numbered
// steps below, and a port should mirror them (same start vectors, same order of steps):
//
//   1. Mean pass: mean_j = (1/rows) sum_r x_rj.
//   2. Start block Q (b = min(components + oversampling, columns) orthonormal vectors of length
//      columns): entries pca_start_value(seed, 0, vector, column), orthonormalised (step 3f).
//   3. Iterate, it = 1..max_iterations:
//      3a. Data pass, per batch Xc = X - mean: Z = Xc Q^T (batch x b), then Y += Z^T Xc (b x columns),
//          so Y = rows C Q^T with C = (1/rows) Xc^T Xc, never formed. The first pass also accumulates
//          the total variance trace(C) = (1/rows) sum (x - mean)^2.
//      3b. Y /= rows; H = Q Y^T = Q C Q^T (b x b), symmetrised.
//      3c. Rayleigh-Ritz: H = V diag(theta) V^T by cyclic Jacobi, sorted descending. The Ritz vectors
//          U = V^T Q span the block, with Rayleigh quotients theta; CU = V^T Y = U C.
//      3d. Convergence: over the top-k Ritz pairs that are not numerically zero, the largest relative
//          change of theta and the largest principal angle between this and the previous top-k
//          subspace, both below their tolerances.
//      3e. If converged or it == max_iterations: the output is U[0..k) and theta[0..k).
//      3f. Q = orthonormalise(CU): modified Gram-Schmidt, twice per vector; a vector that vanishes
//          after the projections (rank deficiency) is replaced by pca_start_value(seed, it, i + b (a + 1), .)
//          for vector i, attempt a = 0, 1, ..., orthonormalised against the vectors before it, so the
//          block stays orthonormal and never NaN. (Step 2 replaces from stream 0 the same way.)
//   4. Coefficients (project_rows): c_r = E (x_r - mean); reconstruction x ~ mean + E^T c.
//
// Determinism: every sum runs in one fixed order (rows in order, columns in order), whatever the number of
// threads and the batch size, so the result is bit-identical for any `threads` and `batch_rows`. Threads
// split the rows (for Z and the coefficients) and the columns (for Y and the mean) of each batch; the
// source is visited from the calling thread. The kernels' SSE2 and AVX2 versions round identically;
// a build that lets the compiler contract a * b + c into FMAs (-march=native without -ffp-contract=off)
// gives other, equally deterministic bits.
//
// Decisions:
// - components > columns is an sgb::InputError (there are only `columns` principal directions; the
//   message says how many to ask for). The oversampling is clamped so that the block fits: b <= columns.
// - components > rows - 1 is allowed: centred data of n rows has rank <= n - 1, and the extra
//   components come out with eigenvalue 0 and arbitrary (but orthonormal) directions.
// - Ritz values below zero_eigenvalue_ratio times the largest are numerically zero: their directions are
//   rounding noise, so they take no part in the convergence test (rank-deficient data converges).
// - If the eigenvalues at the k / k+1 boundary are equal, the top-k subspace is not defined (any split of
//   the cluster will do). When the block holds the whole cluster, Rayleigh-Ritz settles on the split that
//   the data's rounding defines and the test passes (the tests saw that); otherwise the angle test may
//   never pass and the iteration stops at max_iterations with converged = false; a boundary_gap near 0
//   tells the caller why. The eigenvalues and every subspace bounded by gaps are right either way.
// - Eigenvectors carry a sign convention: the entry of largest magnitude (first such) is positive.
// - Eigenvalues are variances (divided by rows, not rows - 1), clamped to >= 0 (a PSD matrix's Ritz
//   values are >= 0; a negative one is rounding).
// - Non-finite input values are an sgb::InputError naming the row and column (misses must be stored as
//   bounded values, METHOD.md 3.3).
#include <cstdint>
#include <functional>
#include <optional>
#include <span>
#include <string>
#include <vector>

namespace sgb::bake {

// Rows [first_row, first_row + row_count) of a row source, row-major: values.size() == row_count * columns.
struct RowBatch {
  uint64_t first_row = 0;
  uint64_t row_count = 0;
  std::span<const float> values;
};

using RowBatchFn = std::function<void(const RowBatch&)>;

// Where the rows come from: memory, a generator, a file. visit(first, count, f) must deliver exactly the
// rows [first, first + count), in order, as one or more consecutive batches; the spans need only live
// during the call to f. The PCA calls visit from one thread at a time, so a source needs no locking.
class RowSource {
 public:
  virtual ~RowSource() = default;
  virtual uint64_t rows() const = 0;
  virtual uint32_t columns() const = 0;
  virtual void visit(uint64_t first, uint64_t count, const RowBatchFn& f) const = 0;
  virtual std::string name() const { return "row source"; }  // for error messages
};

// A row-major matrix in memory, not owned (the span must outlive the source). Batches point into it.
class MatrixRowSource final : public RowSource {
 public:
  MatrixRowSource(uint64_t rows, uint32_t columns, std::span<const float> values,
                  std::string name = "matrix");  // throws sgb::InputError if values.size() != rows * columns
  uint64_t rows() const override { return rows_; }
  uint32_t columns() const override { return columns_; }
  void visit(uint64_t first, uint64_t count, const RowBatchFn& f) const override;
  std::string name() const override { return name_; }

 private:
  uint64_t rows_;
  uint32_t columns_;
  std::span<const float> values_;
  std::string name_;
};

// Rows computed on demand by generate(row, out) into a buffer of at most max_batch_rows rows: the
// matrix is never stored. generate is called in row order from the visiting thread.
class GeneratedRowSource final : public RowSource {
 public:
  using Generator = std::function<void(uint64_t row, std::span<float> out)>;
  GeneratedRowSource(uint64_t rows, uint32_t columns, Generator generate, uint64_t max_batch_rows = 256,
                     std::string name = "generator");
  uint64_t rows() const override { return rows_; }
  uint32_t columns() const override { return columns_; }
  void visit(uint64_t first, uint64_t count, const RowBatchFn& f) const override;
  std::string name() const override { return name_; }

 private:
  uint64_t rows_;
  uint32_t columns_;
  Generator generate_;
  uint64_t max_batch_rows_;
  std::string name_;
  mutable std::vector<float> buffer_;
};

struct PcaOptions {
  uint32_t components = 48;              // k (the paper's N_D)
  uint32_t oversampling = 8;             // p: block of k + p; top-k converge as (lambda_{k+p+1} / lambda_k)^it
  uint32_t max_iterations = 100;         // data passes after the mean pass
  double eigenvalue_tolerance = 1e-6;    // largest relative change of a top-k eigenvalue between iterations
  double angle_tolerance_rad = 1e-4;     // largest principal angle between successive top-k subspaces
  double zero_eigenvalue_ratio = 1e-12;  // eigenvalues below this times the largest are numerically zero
  uint32_t seed = 1;                     // start block and replacement vectors (pca_start_value)
  uint32_t threads = 0;                  // 0: std::thread::hardware_concurrency(); the result does not depend on it
  uint64_t batch_rows = 256;             // rows per visit; the result does not depend on it
};

enum class PcaStop : uint32_t {
  Converged,      // both tolerances met
  MaxIterations,  // max_iterations passes done without meeting them
};

struct PcaIteration {
  uint32_t iteration = 0;                      // 1-based
  uint32_t nonzero_components = 0;             // top-k Ritz values above zero_eigenvalue_ratio * largest
  std::optional<double> eigenvalue_change;     // none on the first iteration
  std::optional<double> angle_rad;             // none on the first iteration
  double pass_ms = 0.0;                        // step 3a
  double small_ms = 0.0;                       // steps 3b-3f
};

struct PcaResult {
  uint64_t rows = 0;
  uint32_t columns = 0;
  uint32_t components = 0;            // k
  uint32_t block = 0;                 // b = min(k + p, columns)
  std::vector<double> mean;           // columns
  std::vector<double> eigenvectors;   // k x columns, row-major, orthonormal rows
  std::vector<double> eigenvalues;    // k, descending: the variance along each eigenvector
  std::vector<double> explained_ratio;   // eigenvalue / total_variance (0 when total_variance == 0)
  std::vector<double> cumulative_ratio;  // partial sums of explained_ratio
  double total_variance = 0.0;        // trace(C) = (1/rows) sum |x - mean|^2
  std::optional<double> boundary_gap;  // (lambda_k - lambda_{k+1}) / lambda_k from the Ritz values; none if b == k
  uint32_t iterations = 0;            // data passes after the mean pass (0 for exact_pca_dense)
  bool converged = false;
  PcaStop stop = PcaStop::MaxIterations;
  std::vector<PcaIteration> history;  // one entry per iteration
  double mean_ms = 0.0;
  double total_ms = 0.0;
};

// Block power iteration, steps 1-3 above. Throws sgb::InputError for bad options (every problem listed
// at once, naming the fields), an empty source or non-finite values; sgb::Error if the source breaks
// its contract.
PcaResult pca_power_iteration(const RowSource& source, const PcaOptions& options = {});

// The exact reference for small data: forms C (columns^2 doubles; at most 1024 columns) and
// diagonalises it completely by cyclic Jacobi. Same mean pass, sign convention and result fields.
PcaResult exact_pca_dense(const RowSource& source, uint32_t components, uint32_t threads = 0);

// Coefficients c_r = E (x_r - mean) of the first `components` eigenvectors (0: all k), delivered per
// batch as row_count x components doubles, row-major.
using CoefficientFn = std::function<void(uint64_t first_row, uint64_t row_count, std::span<const double> coefficients)>;
void project_rows(const PcaResult& pca, const RowSource& source, const CoefficientFn& f, uint32_t components = 0,
                  uint32_t threads = 0, uint64_t batch_rows = 256);
// The same into one rows x components vector (small data).
std::vector<double> project_rows(const PcaResult& pca, const RowSource& source, uint32_t components = 0,
                                 uint32_t threads = 0);

// x ~ mean + sum_{i < coefficients.size()} coefficients[i] E_i, into out (columns).
void reconstruct_row(const PcaResult& pca, std::span<const double> coefficients, std::span<double> out);

// The variance the first `components` eigenvectors leave unexplained: total_variance - sum of their
// eigenvalues (>= 0); as a ratio of total_variance, 1 - cumulative_ratio[components - 1] (0 when the
// data has no variance: the mean alone reconstructs it).
double residual_variance(const PcaResult& pca, uint32_t components);
double residual_variance_ratio(const PcaResult& pca, uint32_t components);
// The smallest N_D in [0, k] with residual_variance_ratio <= max_ratio; none if even k does not reach it.
std::optional<uint32_t> components_for_residual(const PcaResult& pca, double max_ratio);

// The largest principal angle (radians) from span(a) to span(b), where a (a_count x columns) and b
// (b_count x columns) hold orthonormal rows and a_count <= b_count: 0 when span(a) lies in span(b).
// Computed from the residual a - (a b^T) b, accurate for small angles.
double subspace_angle(std::span<const double> a, uint32_t a_count, std::span<const double> b, uint32_t b_count,
                      uint32_t columns);

// The symmetric eigendecomposition by cyclic Jacobi (Golub and Van Loan, Matrix Computations, 4th ed.,
// 8.5.3; Rutishauser's rotation): a is n x n, row-major, symmetric. Returns eigenvalues descending and
// fills vectors (n x n, row-major) with the matching unit eigenvectors as rows. Throws sgb::Error if it has
// not converged in 100 sweeps.
std::vector<double> symmetric_eigen(std::span<const double> a, uint32_t n, std::vector<double>& vectors);

// The start and replacement vectors' entries, uniform in [-1, 1) with 24 random bits (exact in float and
// double): a 32-bit counter-based hash that a shader computes identically. stream 0 is the start block,
// stream it the replacements made in iteration it.
double pca_start_value(uint32_t seed, uint32_t stream, uint32_t vector, uint32_t column);

// Pieces of pca_power_iteration() that the device PCA (bake/device_pca.h) shares, so that both
// check, visit and finish alike:
// the options' checks (sgb::InputError listing every problem, naming the fields);
void check_pca_options(const RowSource& source, const PcaOptions& options);
// every row in batches of at most batch_rows, the RowSource contract checked (sgb::Error naming the source);
void visit_all_rows(const RowSource& source, uint64_t batch_rows, const RowBatchFn& f);
// sgb::InputError naming the first non-finite value's row and column (returns if there is none);
void throw_if_not_finite(const RowSource& source, uint64_t batch_rows);
// eigenvalues clamped to >= 0, the sign convention, explained and cumulative ratios from total_variance;
void finish_pca_result(PcaResult& result);
// boundary_gap from the b Ritz values (descending): none if b == k.
std::optional<double> pca_boundary_gap(std::span<const double> ritz_values, uint32_t k);

// Float copies for bake files and textures (eigenvectors, mean, coefficients).
std::vector<float> to_float32(std::span<const double> values);

}  // namespace sgb::bake
