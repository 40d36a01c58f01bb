// The per-vertex building blocks of the weight fit: the exact simplex-constrained QP (active set) and the
// DQS point Jacobian with respect to the weights. See weight_fit.h.
#include <algorithm>
#include <cmath>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/QR>

#include "rigsolve/fitting/weight_fit.h"

namespace rigsolve::internal {
namespace {

using Eigen::MatrixXd;
using Eigen::VectorXd;

// The minimiser of ½ zᵀHz − gᵀz on {Σ z = 1, z_i = 0 for i not in `free`}, through the KKT system
//   [H_FF 1; 1ᵀ 0] [z_F; −ν] = [g_F; 1].
// A well-conditioned H_FF goes through Cholesky (z = H⁻¹g + H⁻¹1 (1 − 1ᵀH⁻¹g) / 1ᵀH⁻¹1); otherwise the
// whole KKT matrix through a complete orthogonal decomposition, whose least-squares, least-norm solution
// is a minimiser when the system is singular (it is always consistent for H = AᵀA, g = Aᵀb). Returns
// false when the KKT matrix is rank-deficient (the minimiser is not unique).
bool EqualityQp(const MatrixXd& h, const VectorXd& g, const std::vector<int>& free, VectorXd* z) {
  const int n = static_cast<int>(free.size());
  MatrixXd hf(n, n);
  VectorXd gf(n);
  for (int a = 0; a < n; ++a) {
    gf(a) = g(free[a]);
    for (int b = 0; b < n; ++b) hf(a, b) = h(free[a], free[b]);
  }
  VectorXd zf;
  bool full_rank = true, done = false;
  Eigen::LLT<MatrixXd> llt(hf);
  if (llt.info() == Eigen::Success) {
    const VectorXd d = llt.matrixLLT().diagonal();
    if (d.minCoeff() > 1e-7 * d.maxCoeff()) {  // cond(H_FF) below ~1e14
      const VectorXd hg = llt.solve(gf), h1 = llt.solve(VectorXd::Ones(n));
      const double s1 = h1.sum();
      if (s1 > 0) {
        zf = hg + h1 * ((1 - hg.sum()) / s1);
        done = zf.allFinite();
      }
    }
  }
  if (!done) {
    MatrixXd kkt = MatrixXd::Zero(n + 1, n + 1);
    kkt.topLeftCorner(n, n) = hf;
    kkt.block(0, n, n, 1).setOnes();
    kkt.block(n, 0, 1, n).setOnes();
    VectorXd rhs(n + 1);
    rhs << gf, 1.0;
    Eigen::CompleteOrthogonalDecomposition<MatrixXd> cod(kkt);
    cod.setThreshold(1e-11);
    zf = cod.solve(rhs).head(n);
    full_rank = cod.rank() == n + 1;
  }
  z->setZero(h.rows());
  for (int a = 0; a < n; ++a) (*z)(free[a]) = zf(a);
  return full_rank;
}

}  // namespace

SimplexQpInfo SolveSimplexQp(const MatrixXd& h_in, const VectorXd& g_in, VectorXd* w) {
  SimplexQpInfo info;
  const int n = static_cast<int>(h_in.rows());
  if (n == 0) {
    w->resize(0);
    return info;
  }
  // Scaled so that max diag H = 1: the tolerances below are then relative.
  double scale = h_in.diagonal().cwiseAbs().maxCoeff();
  if (!(scale > 0) || !std::isfinite(scale)) scale = 1;
  const MatrixXd h = h_in / scale;
  const VectorXd g = g_in / scale;

  const bool feasible = w->size() == n && w->allFinite() && w->minCoeff() >= 0 && std::abs(w->sum() - 1) < 1e-9;
  if (feasible) {
    *w /= w->sum();
  } else {  // the best vertex of the simplex
    int best = 0;
    for (int i = 1; i < n; ++i) {
      if (0.5 * h(i, i) - g(i) < 0.5 * h(best, best) - g(best)) best = i;
    }
    w->setZero(n);
    (*w)(best) = 1;
  }
  std::vector<int> free;
  for (int i = 0; i < n; ++i) {
    if ((*w)(i) > 0) free.push_back(i);
  }
  constexpr double kTolerance = 1e-13;  // on the scaled multipliers
  const int cap = 4 * n + 20;
  VectorXd z;
  bool rank_ok = true;
  int entered = -1;
  for (;;) {
    // Inner loop: move to the free set's equality minimiser, cutting back at the boundary.
    bool stuck = false;
    for (;;) {
      rank_ok = EqualityQp(h, g, free, &z);
      double alpha = 1;
      int block = -1;
      for (int i : free) {
        if (z(i) <= 0) {
          const double a = (*w)(i) <= 0 ? 0.0 : (*w)(i) / ((*w)(i) - z(i));
          if (a < alpha) {
            alpha = a;
            block = i;
          }
        }
      }
      if (block < 0) {
        *w = z;
        break;
      }
      if (block == entered && alpha == 0) {  // the joint just freed cannot enter: numerically degenerate
        (*w)(block) = 0;
        free.erase(std::find(free.begin(), free.end(), block));
        stuck = true;
        break;
      }
      *w += alpha * (z - *w);
      std::vector<int> keep;
      for (int i : free) {
        if (i != block && (*w)(i) > 0) {
          keep.push_back(i);
        } else {
          (*w)(i) = 0;
        }
      }
      free.swap(keep);
      entered = -1;
      if (++info.iterations >= cap) break;
    }
    if (stuck) {
      info.degenerate = true;
      break;
    }
    if (info.iterations >= cap) {
      info.capped = true;
      break;
    }
    // Optimality: every zero weight's multiplier (gradient minus the equality multiplier) >= 0.
    const VectorXd grad = h * (*w) - g;
    double nu = 0;
    for (int i : free) nu += grad(i);
    nu /= static_cast<double>(free.size());
    int enter = -1;
    double most = -kTolerance;
    for (int i = 0; i < n; ++i) {
      if ((*w)(i) != 0) continue;
      const double lambda = grad(i) - nu;
      if (lambda < most) {
        most = lambda;
        enter = i;
      }
    }
    if (enter < 0) break;
    free.push_back(enter);
    entered = enter;
    if (++info.iterations >= cap) {
      info.capped = true;
      break;
    }
  }
  if (!rank_ok) info.degenerate = true;
  // Rounding: clamp and renormalise.
  *w = w->cwiseMax(0.0);
  const double sum = w->sum();
  if (sum > 0) *w /= sum;
  return info;
}

bool DqsPointAndJacobian(std::span<const JointRigidStretch<double>> splits, const double* w,
                         const Eigen::Vector3d& rest, Eigen::Vector3d* point,
                         Eigen::Matrix<double, 3, Eigen::Dynamic>* jacobian) {
  const int n = static_cast<int>(splits.size());
  jacobian->setZero(3, n);
  int pivot = -1;  // as PivotSlot: the largest weight, first on ties
  for (int i = 0; i < n; ++i) {
    if (pivot < 0 || w[pivot] < w[i]) pivot = i;
  }
  if (pivot < 0) return false;
  const Eigen::Vector4d pivot_real = splits[pivot].dq.real.coeffs();
  Eigen::Quaterniond qb(0, 0, 0, 0), db(0, 0, 0, 0);
  Eigen::Matrix3d stretch = Eigen::Matrix3d::Zero();
  for (int i = 0; i < n; ++i) {
    const double s = pivot_real.dot(splits[i].dq.real.coeffs()) < 0 ? -w[i] : w[i];
    qb.coeffs() += splits[i].dq.real.coeffs() * s;
    db.coeffs() += splits[i].dq.dual.coeffs() * s;
    stretch += splits[i].stretch * w[i];
  }
  const double n2 = qb.coeffs().squaredNorm();
  if (!(n2 > 1e-16)) {
    const DualQuaternion<double>& p = splits[pivot].dq;
    *point = p.real.toRotationMatrix() * (stretch * rest) + p.Translation();
    return false;
  }
  // p = vec(q y q̄ + 2 d q̄) / |q|², y = S x (pure quaternion), q, d the blended real and dual parts.
  const Eigen::Vector3d y = stretch * rest;
  const Eigen::Quaterniond yq(0, y.x(), y.y(), y.z());
  const Eigen::Quaterniond qc = qb.conjugate();
  const Eigen::Quaterniond qy = qb * yq;
  const Eigen::Vector3d num = (qy * qc).vec() + 2 * (db * qc).vec();
  *point = num / n2;
  for (int i = 0; i < n; ++i) {
    const double s = pivot_real.dot(splits[i].dq.real.coeffs()) < 0 ? -1.0 : 1.0;
    Eigen::Quaterniond dq, dd;
    dq.coeffs() = splits[i].dq.real.coeffs() * s;
    dd.coeffs() = splits[i].dq.dual.coeffs() * s;
    const Eigen::Vector3d dy = splits[i].stretch * rest;
    const Eigen::Quaterniond dyq(0, dy.x(), dy.y(), dy.z());
    const Eigen::Quaterniond dqc = dq.conjugate();
    const Eigen::Vector3d dnum = (dq * yq * qc).vec() + (qy * dqc).vec() + (qb * dyq * qc).vec() +
                                 2 * ((dd * qc).vec() + (db * dqc).vec());
    jacobian->col(i) = dnum / n2 - *point * (2 * qb.coeffs().dot(dq.coeffs()) / n2);
  }
  return true;
}

}  // namespace rigsolve::internal
