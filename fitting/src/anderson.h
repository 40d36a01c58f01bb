// Anderson acceleration (type II, Walker & Ni 2011) of a fixed-point iteration x <- G(x): from the last
// m pairs (x_i, G(x_i)) it extrapolates x_{k+1} = G(x_k) − ΔG γ, with γ minimising |f_k − ΔF γ| over the
// differences of the residuals f_i = G(x_i) − x_i. For the weight/transform alternation of Decompose,
// which converges linearly; the caller safeguards (rejects an extrapolation that raises the error and
// resets). Not installed.
#pragma once

#include <deque>

#include <Eigen/Core>
#include <Eigen/QR>

namespace rigsolve::internal {

class AndersonAccelerator {
 public:
  explicit AndersonAccelerator(int depth) : depth_(depth) {}

  void Reset() {
    prev_f_.resize(0);
    df_.clear();
    dg_.clear();
  }

  // The next iterate from x_k and G(x_k) (same size every call until Reset).
  Eigen::VectorXd Step(const Eigen::VectorXd& x, const Eigen::VectorXd& gx) {
    const Eigen::VectorXd f = gx - x;
    if (prev_f_.size() == f.size()) {
      df_.push_back(f - prev_f_);
      dg_.push_back(gx - prev_g_);
      if (static_cast<int>(df_.size()) > depth_) {
        df_.pop_front();
        dg_.pop_front();
      }
    }
    prev_f_ = f;
    prev_g_ = gx;
    if (df_.empty()) return gx;
    const int m = static_cast<int>(df_.size());
    Eigen::MatrixXd a(f.size(), m);
    for (int i = 0; i < m; ++i) a.col(i) = df_[i];
    const Eigen::VectorXd gamma = a.colPivHouseholderQr().solve(f);
    if (!gamma.allFinite()) return gx;
    Eigen::VectorXd next = gx;
    for (int i = 0; i < m; ++i) next -= gamma(i) * dg_[i];
    return next;
  }

 private:
  int depth_;
  Eigen::VectorXd prev_f_, prev_g_;
  std::deque<Eigen::VectorXd> df_, dg_;
};

}  // namespace rigsolve::internal
