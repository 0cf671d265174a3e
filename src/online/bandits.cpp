#include "grpo/online/bandits.hpp"

#include "data/random.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

namespace grpo::online {
namespace {

double dot(const std::vector<double>& a, const std::vector<double>& b) {
  double s = 0;
  for (std::size_t i = 0; i < a.size(); ++i) s += a[i] * b[i];
  return s;
}

// y = M x for a row-major square M.
std::vector<double> mat_vec(const std::vector<double>& m, const std::vector<double>& x) {
  const auto n = x.size();
  std::vector<double> y(n, 0.0);
  for (std::size_t i = 0; i < n; ++i)
    for (std::size_t j = 0; j < n; ++j) y[i] += m[i * n + j] * x[j];
  return y;
}

// Lower Cholesky factor of a symmetric positive definite row-major matrix.
std::vector<double> cholesky(std::vector<double> m, std::size_t n) {
  for (std::size_t j = 0; j < n; ++j) {
    double d = m[j * n + j];
    for (std::size_t k = 0; k < j; ++k) d -= m[j * n + k] * m[j * n + k];
    if (!(d > 0)) throw std::runtime_error("bandit: the posterior precision is not positive definite");
    const double l = std::sqrt(d);
    m[j * n + j] = l;
    for (std::size_t i = j + 1; i < n; ++i) {
      double s = m[i * n + j];
      for (std::size_t k = 0; k < j; ++k) s -= m[i * n + k] * m[j * n + k];
      m[i * n + j] = s / l;
    }
    for (std::size_t k = j + 1; k < n; ++k) m[j * n + k] = 0;
  }
  return m;
}

// Solves L L^T x = b.
std::vector<double> cholesky_solve(const std::vector<double>& l, std::vector<double> b) {
  const auto n = b.size();
  for (std::size_t i = 0; i < n; ++i) {
    for (std::size_t k = 0; k < i; ++k) b[i] -= l[i * n + k] * b[k];
    b[i] /= l[i * n + i];
  }
  for (std::size_t i = n; i-- > 0;) {
    for (std::size_t k = i + 1; k < n; ++k) b[i] -= l[k * n + i] * b[k];
    b[i] /= l[i * n + i];
  }
  return b;
}

// Solves L^T x = z (a draw with covariance (L L^T)^-1 from z ~ N(0, I)).
std::vector<double> upper_solve(const std::vector<double>& l, std::vector<double> z) {
  const auto n = z.size();
  for (std::size_t i = n; i-- > 0;) {
    for (std::size_t k = i + 1; k < n; ++k) z[i] -= l[k * n + i] * z[k];
    z[i] /= l[i * n + i];
  }
  return z;
}

double sigmoid(double z) { return z >= 0 ? 1.0 / (1.0 + std::exp(-z)) : std::exp(z) / (1.0 + std::exp(z)); }

double uniform(std::uint64_t& rng) { return (static_cast<double>(data::detail::splitmix64(rng) >> 11) + 0.5) * (1.0 / 9007199254740992.0); }

double normal(std::uint64_t& rng) {  // Box-Muller, one value per two uniforms
  const double u = uniform(rng), v = uniform(rng);
  return std::sqrt(-2.0 * std::log(u)) * std::cos(6.283185307179586 * v);
}

void check(bool ok, const std::string& what) {
  if (!ok) throw std::invalid_argument("bandit: " + what);
}

void check_arm(int arm, std::size_t arms) {
  check(arm >= 0 && static_cast<std::size_t>(arm) < arms, "arm " + std::to_string(arm) + " out of range");
}

void check_input(const std::vector<double>& x, std::size_t dim, int arm, std::size_t arms) {
  check(x.size() == dim, "features have " + std::to_string(x.size()) + " values, expected " + std::to_string(dim));
  check_arm(arm, arms);
}

}  // namespace

LinUcb::LinUcb(std::size_t arms, std::size_t dim, const LinUcbOptions& options)
    : arms_(arms), dim_(dim), options_(options) {
  check(arms > 0 && dim > 0, "needs at least one arm and one feature");
  check(options.ridge > 0 && options.alpha >= 0, "ridge must be > 0 and alpha >= 0");
  std::vector<double> inv(dim * dim, 0.0);
  for (std::size_t i = 0; i < dim; ++i) inv[i * dim + i] = 1.0 / options.ridge;
  a_inv_.assign(arms, inv);
  b_.assign(arms, std::vector<double>(dim, 0.0));
}

std::vector<double> LinUcb::theta(int arm) const {
  check_arm(arm, arms_);
  return mat_vec(a_inv_[static_cast<std::size_t>(arm)], b_[static_cast<std::size_t>(arm)]);
}

std::vector<double> LinUcb::scores(const std::vector<double>& x, const std::vector<double>& offsets) const {
  check(offsets.size() == arms_, "expected " + std::to_string(arms_) + " offsets");
  check(x.size() == dim_, "features have " + std::to_string(x.size()) + " values, expected " + std::to_string(dim_));
  std::vector<double> out;
  for (std::size_t k = 0; k < arms_; ++k) {
    const auto ax = mat_vec(a_inv_[k], x);
    out.push_back(offsets[k] + dot(theta(static_cast<int>(k)), x) + options_.alpha * std::sqrt(std::max(0.0, dot(x, ax))));
  }
  return out;
}

int LinUcb::choose(const std::vector<double>& x, const std::vector<double>& offsets) const {
  const auto s = scores(x, offsets);
  std::size_t best = 0;
  for (std::size_t k = 1; k < s.size(); ++k)
    if (s[k] > s[best]) best = k;
  return static_cast<int>(best);
}

void LinUcb::update(const std::vector<double>& x, int arm, double reward, double offset) {
  check_input(x, dim_, arm, arms_);
  auto& inv = a_inv_[static_cast<std::size_t>(arm)];
  // Sherman-Morrison: (A + x x^T)^-1 = A^-1 - (A^-1 x)(A^-1 x)^T / (1 + x^T A^-1 x).
  const auto ax = mat_vec(inv, x);
  const double denom = 1.0 + dot(x, ax);
  for (std::size_t i = 0; i < dim_; ++i)
    for (std::size_t j = 0; j < dim_; ++j) inv[i * dim_ + j] -= ax[i] * ax[j] / denom;
  auto& b = b_[static_cast<std::size_t>(arm)];
  for (std::size_t i = 0; i < dim_; ++i) b[i] += (reward - offset) * x[i];
}

LogisticThompson::LogisticThompson(std::size_t arms, std::size_t dim, const LogisticThompsonOptions& options)
    : dim_(dim), options_(options) {
  check(arms > 0 && dim > 0, "needs at least one arm and one feature");
  check(options.prior_precision > 0 && options.scale >= 0 && options.newton_steps >= 1,
        "prior precision must be > 0, scale >= 0, Newton steps >= 1");
  Arm a;
  a.mean.assign(dim, 0.0);
  a.chol.assign(dim * dim, 0.0);
  for (std::size_t i = 0; i < dim; ++i) a.chol[i * dim + i] = std::sqrt(options.prior_precision);
  arms_.assign(arms, a);
}

const std::vector<double>& LogisticThompson::mean(int arm) const {
  check_arm(arm, arms_.size());
  return arms_[static_cast<std::size_t>(arm)].mean;
}

double LogisticThompson::probability(const std::vector<double>& x, int arm, double offset) const {
  check_input(x, dim_, arm, arms_.size());
  return sigmoid(offset + dot(arms_[static_cast<std::size_t>(arm)].mean, x));
}

int LogisticThompson::choose(const std::vector<double>& x, const std::vector<double>& offsets, std::uint64_t& rng) const {
  check(offsets.size() == arms_.size(), "expected " + std::to_string(arms_.size()) + " offsets");
  int best = 0;
  double best_score = 0;
  for (std::size_t k = 0; k < arms_.size(); ++k) {
    check_input(x, dim_, static_cast<int>(k), arms_.size());
    const auto& a = arms_[k];
    std::vector<double> z(dim_);
    for (auto& v : z) v = normal(rng);  // always drawn: the stream does not depend on the scale
    const auto noise = upper_solve(a.chol, z);
    double score = offsets[k];
    for (std::size_t i = 0; i < dim_; ++i) score += (a.mean[i] + options_.scale * noise[i]) * x[i];
    if (k == 0 || score > best_score) {
      best = static_cast<int>(k);
      best_score = score;
    }
  }
  return best;
}

void LogisticThompson::update(const std::vector<double>& x, int arm, bool approved, double offset) {
  check_input(x, dim_, arm, arms_.size());
  auto& a = arms_[static_cast<std::size_t>(arm)];
  a.xs.push_back(x);
  a.offsets.push_back(offset);
  a.ys.push_back(approved ? 1.0 : 0.0);
  refit(a);
}

void LogisticThompson::refit(Arm& a) const {
  // Newton's method on the log posterior: gradient g = sum (y - p) x - prior theta,
  // precision H = prior I + sum p (1 - p) x x^T. The posterior's precision is the last step's H
  // (at the mean before that step's move, which is small after the first answers).
  const auto n = dim_;
  std::vector<double> h;
  for (int step = 0; step < options_.newton_steps; ++step) {
    std::vector<double> g(n, 0.0);
    h.assign(n * n, 0.0);
    for (std::size_t i = 0; i < n; ++i) {
      g[i] = -options_.prior_precision * a.mean[i];
      h[i * n + i] = options_.prior_precision;
    }
    for (std::size_t s = 0; s < a.xs.size(); ++s) {
      const auto& x = a.xs[s];
      const double p = sigmoid(a.offsets[s] + dot(a.mean, x));
      const double w = p * (1 - p);
      for (std::size_t i = 0; i < n; ++i) {
        g[i] += (a.ys[s] - p) * x[i];
        for (std::size_t j = 0; j <= i; ++j) h[i * n + j] += w * x[i] * x[j];
      }
    }
    for (std::size_t i = 0; i < n; ++i)
      for (std::size_t j = i + 1; j < n; ++j) h[i * n + j] = h[j * n + i];
    a.chol = cholesky(h, n);
    const auto delta = cholesky_solve(a.chol, g);
    for (std::size_t i = 0; i < n; ++i) a.mean[i] += delta[i];
  }
}

}  // namespace grpo::online
