// Transform fitting (see transform_fit.h): per frame, rigid-attachment Kabsch start, SSDR bone sweeps,
// then Levenberg–Marquardt over all bones (LBS in Gram form, DQS by central differences).
#include "rigsolve/fitting/transform_fit.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <string>
#include <vector>

#include <Eigen/Cholesky>

#include "rigsolve/skin/dqs.h"
#include "rigsolve/skin/rigid_stretch.h"
#include "transform_fit_ceres.h"
#include "weight_fit_common.h"

namespace rigsolve {

namespace internal {

bool WeightedKabsch(std::span<const Eigen::Vector3d> p, std::span<const Eigen::Vector3d> q, std::span<const double> c,
                    Eigen::Matrix3d* r, Eigen::Vector3d* t) {
  double sum = 0;
  Eigen::Vector3d pc = Eigen::Vector3d::Zero(), qc = Eigen::Vector3d::Zero();
  for (size_t i = 0; i < p.size(); ++i) {
    sum += c[i];
    pc += c[i] * p[i];
    qc += c[i] * q[i];
  }
  if (!(sum > 0)) {
    r->setIdentity();
    t->setZero();
    return false;
  }
  pc /= sum;
  qc /= sum;
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (size_t i = 0; i < p.size(); ++i) cov += c[i] * (q[i] - qc) * (p[i] - pc).transpose();
  *r = NearestRotation(cov);
  *t = qc - *r * pc;
  return true;
}

}  // namespace internal

namespace {

using Eigen::Matrix3d;
using Eigen::MatrixXd;
using Eigen::Vector3d;
using Eigen::VectorXd;

std::string Prefix() { return "FitTransforms: "; }

int JointCount(const TransformFitProblem& p) {
  if (p.num_joints > 0) return p.num_joints;
  if (!p.initial.empty()) return static_cast<int>(p.initial[0].size());
  int max_joint = -1;
  const SkinWeights& w = *p.weights;
  for (size_t i = 0; i < w.weights.size(); ++i) {
    if (w.weights[i] > 0) max_joint = std::max<int>(max_joint, w.joints[i]);
  }
  return max_joint + 1;
}

struct Bone {
  Matrix3d r = Matrix3d::Identity();
  Vector3d t = Vector3d::Zero();
  Affine3<double> Affine() const {
    Affine3<double> a;
    a.linear() = r;
    a.translation() = t;
    return a;
  }
};

struct Shared {
  const TransformFitProblem* p = nullptr;
  const TransformFitOptions* o = nullptr;
  int nv = 0, nj = 0, k = 0;
  std::vector<std::vector<std::pair<int, double>>> bone_vertices;  // per joint: (vertex, weight > 0)
  std::vector<uint8_t> free;                                       // supported and not locked
  // The LBS Gram matrix G = Σ_v c_v x_v x_vᵀ (4J x 4J, x_v's block j = w_vj [p_v − p0; 1]) and the
  // joints each joint shares vertices with (the non-zero blocks of G, j itself included). With it a
  // frame's LBS error is a quadratic in the 3 x 4J matrix A = [A_0 .. A_J-1] of centred bone
  // transforms, E(A) = tr(A G Aᵀ) − 2 tr(A Cᵀ) + S, whose sweeps and Gauss–Newton steps cost
  // O(J²), not O(V): only C and S (one pass over the vertices) depend on the frame.
  MatrixXd gram;
  std::vector<std::vector<int>> coupled;
  Vector3d p0 = Vector3d::Zero();  // confidence-weighted rest centroid
  double Confidence(int v) const { return p->confidence.empty() ? 1.0 : p->confidence[v]; }
};

struct FrameResult {
  double error_before = 0, error_after = 0, max_error = 0;  // Σ |·|² and max |·| over vertices
  int sweeps = 0, refine_iterations = 0;
  std::string ceres_termination;  // on the Ceres backend
};

Vector3d Rest(const Shared& s, int v) { return s.p->rest->row(v).transpose(); }

// The posed position of v under the bones (method of the options).
Vector3d Skin(const Shared& s, int v, std::span<const Bone> bones, std::span<const JointRigidStretch<double>> splits,
              bool dqs) {
  const SkinWeights& w = *s.p->weights;
  const size_t base = static_cast<size_t>(v) * w.influences;
  const Vector3d p = Rest(s, v);
  if (dqs) {
    return ApplyPoint(DqsVertexTransform<double, float>(splits, &w.joints[base], &w.weights[base], w.influences), p);
  }
  Vector3d q = Vector3d::Zero();
  for (int i = 0; i < w.influences; ++i) {
    const float wi = w.weights[base + i];
    if (wi > 0) q += wi * (bones[w.joints[base + i]].r * p + bones[w.joints[base + i]].t);
  }
  return q;
}

JointRigidStretch<double> Split(const Bone& b) {
  JointRigidStretch<double> s;
  Eigen::Quaterniond q(b.r);
  q.normalize();
  s.dq = DualQuaternion<double>::FromRigid(q, b.t);
  return s;
}

double FrameError(const Shared& s, const Points3d& obs, std::span<const Bone> bones, bool dqs, double* max_err,
                  bool weighted) {
  std::vector<JointRigidStretch<double>> splits;
  if (dqs) {
    splits.resize(bones.size());
    for (size_t j = 0; j < bones.size(); ++j) splits[j] = Split(bones[j]);
  }
  double sum = 0;
  if (max_err != nullptr) *max_err = 0;
  for (int v = 0; v < s.nv; ++v) {
    const double e2 = (Skin(s, v, bones, splits, dqs) - obs.row(v).transpose()).squaredNorm();
    sum += weighted ? s.Confidence(v) * e2 : e2;
    if (max_err != nullptr) *max_err = std::max(*max_err, std::sqrt(e2));
  }
  return sum;
}

Matrix3d Hat(const Vector3d& a) {
  Matrix3d m;
  m << 0, -a.z(), a.y(), a.z(), 0, -a.x(), -a.y(), a.x(), 0;
  return m;
}

Bone Perturbed(const Bone& b, const Eigen::Matrix<double, 6, 1>& d) {
  Bone out = b;
  const Vector3d w = d.head<3>();
  const double angle = w.norm();
  if (angle > 0) out.r = Eigen::AngleAxisd(angle, w / angle).toRotationMatrix() * b.r;
  out.t = b.t + d.tail<3>();
  return out;
}

// Parameter block of each free joint (6 per joint, in joint order), -1 for fixed ones; *count gets the
// number of free joints.
std::vector<int> FreeBlocks(const Shared& s, int* count) {
  std::vector<int> block(s.nj, -1);
  *count = 0;
  for (int j = 0; j < s.nj; ++j) {
    if (s.free[j]) block[j] = (*count)++;
  }
  return block;
}

// Levenberg–Marquardt on the DQS error over the free bones' 6-vectors (rotation increment, translation
// increment), central-difference Jacobian (LBS refines in Gram form: GramRefine).
int RefineDqs(const Shared& s, const Points3d& obs, double scale, std::vector<Bone>* bones) {
  int nfree = 0;
  const std::vector<int> block = FreeBlocks(s, &nfree);
  if (nfree == 0) return 0;
  const int np = 6 * nfree;
  const SkinWeights& w = *s.p->weights;
  double cost = FrameError(s, obs, *bones, true, nullptr, true);
  double mu = -1;
  int iterations = 0;
  std::vector<JointRigidStretch<double>> splits(s.nj), local(s.k);
  std::vector<uint16_t> local_joints(s.k);
  for (int it = 0; it < s.o->max_refine_iterations; ++it) {
    ++iterations;
    MatrixXd h = MatrixXd::Zero(np, np);
    VectorXd g = VectorXd::Zero(np);
    for (int j = 0; j < s.nj; ++j) splits[j] = Split((*bones)[j]);
    Eigen::Matrix<double, 3, Eigen::Dynamic> jv(3, 6 * s.k);
    for (int v = 0; v < s.nv; ++v) {
      const double c = s.Confidence(v);
      if (c == 0) continue;
      const size_t base = static_cast<size_t>(v) * s.k;
      const Vector3d p = Rest(s, v);
      const Vector3d r = Skin(s, v, *bones, splits, true) - obs.row(v).transpose();
      jv.setZero();
      for (int i = 0; i < s.k; ++i) {
        local[i] = splits[std::min<int>(w.joints[base + i], s.nj - 1)];
        local_joints[i] = static_cast<uint16_t>(i);
      }
      for (int i = 0; i < s.k; ++i) {
        const int j = w.joints[base + i];
        const double wi = w.weights[base + i];
        if (!(wi > 0) || block[j] < 0) continue;
        for (int e = 0; e < 6; ++e) {
          const double step = e < 3 ? 1e-6 : 1e-6 * scale;
          Eigen::Matrix<double, 6, 1> d = Eigen::Matrix<double, 6, 1>::Zero();
          Vector3d plus, minus;
          for (int sign = 0; sign < 2; ++sign) {
            d(e) = sign == 0 ? step : -step;
            local[i] = Split(Perturbed((*bones)[j], d));
            const Vector3d q = ApplyPoint(DqsVertexTransform<double, float>(local, local_joints.data(), &w.weights[base], s.k), p);
            (sign == 0 ? plus : minus) = q;
          }
          local[i] = splits[j];
          jv.col(6 * i + e) = (plus - minus) / (2 * step);
        }
      }
      for (int a = 0; a < s.k; ++a) {
        const int ja = w.joints[base + a];
        if (!(w.weights[base + a] > 0) || block[ja] < 0) continue;
        const auto ja_cols = jv.middleCols<6>(6 * a);
        g.segment<6>(6 * block[ja]) += c * ja_cols.transpose() * r;
        for (int b = 0; b < s.k; ++b) {
          const int jb = w.joints[base + b];
          if (!(w.weights[base + b] > 0) || block[jb] < 0) continue;
          h.block<6, 6>(6 * block[ja], 6 * block[jb]) += c * ja_cols.transpose() * jv.middleCols<6>(6 * b);
        }
      }
    }
    const double dmax = std::max(h.diagonal().maxCoeff(), 1e-300);
    if (mu < 0) mu = 1e-8;
    bool accepted = false;
    while (!accepted) {
      MatrixXd hd = h;
      hd.diagonal() += mu * (h.diagonal().array() + 1e-12 * dmax).matrix();
      const VectorXd delta = -hd.ldlt().solve(g);
      std::vector<Bone> trial = *bones;
      for (int j = 0; j < s.nj; ++j) {
        if (block[j] >= 0) trial[j] = Perturbed((*bones)[j], delta.segment<6>(6 * block[j]));
      }
      const double trial_cost = FrameError(s, obs, trial, true, nullptr, true);
      if (delta.allFinite() && trial_cost < cost) {
        const double decrease = cost - trial_cost;
        *bones = trial;
        cost = trial_cost;
        mu = std::max(mu / 10, 1e-12);
        accepted = true;
        if (decrease <= 1e-14 * cost || delta.cwiseAbs().maxCoeff() < 1e-14 * std::max(scale, 1.0)) return iterations;
      } else {
        mu *= 10;
        if (mu > 1e8) return iterations;  // no descent left at this precision
      }
    }
  }
  return iterations;
}


// ---- The LBS error in Gram form (see Shared::gram) --------------------------------------------------------

// A frame's linear term C = Σ_v c_v (o_v − o0) x_vᵀ (3 x 4J), S = Σ_v c_v |o_v − o0|² and the centre o0.
struct FrameGram {
  Eigen::Matrix<double, 3, Eigen::Dynamic> c;
  double s = 0;
  Vector3d o0 = Vector3d::Zero();
};

FrameGram MakeFrameGram(const Shared& s, const Points3d& obs) {
  FrameGram fg;
  const SkinWeights& w = *s.p->weights;
  double csum = 0;
  for (int v = 0; v < s.nv; ++v) {
    const double c = s.Confidence(v);
    csum += c;
    fg.o0 += c * obs.row(v).transpose();
  }
  if (csum > 0) fg.o0 /= csum;
  fg.c.setZero(3, 4 * s.nj);
  for (int v = 0; v < s.nv; ++v) {
    const double c = s.Confidence(v);
    if (c == 0) continue;
    const Vector3d o = obs.row(v).transpose() - fg.o0;
    Eigen::Vector4d x;
    x << Rest(s, v) - s.p0, 1.0;
    fg.s += c * o.squaredNorm();
    const size_t base = static_cast<size_t>(v) * s.k;
    for (int i = 0; i < s.k; ++i) {
      const double wi = w.weights[base + i];
      if (wi > 0) fg.c.middleCols<4>(4 * w.joints[base + i]).noalias() += (c * wi) * o * x.transpose();
    }
  }
  return fg;
}

using GramA = Eigen::Matrix<double, 3, Eigen::Dynamic>;  // 3 x 4J centred transforms

// Bone j in centred coordinates: A_j [p − p0; 1] + o0 = R p + t.
void ToCentred(const Shared& s, const FrameGram& fg, std::span<const Bone> bones, GramA* a) {
  a->resize(3, 4 * s.nj);
  for (int j = 0; j < s.nj; ++j) {
    a->block<3, 3>(0, 4 * j) = bones[j].r;
    a->col(4 * j + 3) = bones[j].t + bones[j].r * s.p0 - fg.o0;
  }
}

void FromCentred(const Shared& s, const FrameGram& fg, const GramA& a, std::vector<Bone>* bones) {
  for (int j = 0; j < s.nj; ++j) {
    if (!s.free[j]) continue;
    (*bones)[j].r = a.block<3, 3>(0, 4 * j);
    (*bones)[j].t = a.col(4 * j + 3) - (*bones)[j].r * s.p0 + fg.o0;
  }
}

// (A G) restricted to column block j: Σ_k A_k G_kj over the joints coupled to j.
Eigen::Matrix<double, 3, 4> AG(const Shared& s, const GramA& a, int j) {
  Eigen::Matrix<double, 3, 4> m = Eigen::Matrix<double, 3, 4>::Zero();
  for (int k : s.coupled[j]) m.noalias() += a.middleCols<4>(4 * k) * s.gram.block<4, 4>(4 * k, 4 * j);
  return m;
}

double GramError(const Shared& s, const FrameGram& fg, const GramA& a) {
  double e = fg.s;
  for (int j = 0; j < s.nj; ++j) {
    if (s.coupled[j].empty()) continue;
    const Eigen::Matrix<double, 3, 4> m = AG(s, a, j) - 2 * fg.c.middleCols<4>(4 * j);
    e += (a.middleCols<4>(4 * j).array() * m.array()).sum();
  }
  return e;
}

// One SSDR sweep in Gram form: bone by bone, the exact minimiser with the others fixed. With the bone's
// block G_jj = [S s; sᵀ σ] and Z = C_j − Σ_{k≠j} A_k G_kj, the best translation is (z − R s) / σ and the
// rotation maximises tr(R Mᵀ), M = Z_3 − z sᵀ / σ: the polar factor of M (Kabsch, reflection guarded).
void GramSweep(const Shared& s, const FrameGram& fg, GramA* a) {
  for (int j = 0; j < s.nj; ++j) {
    if (!s.free[j]) continue;
    const Eigen::Matrix4d gjj = s.gram.block<4, 4>(4 * j, 4 * j);
    const double sigma = gjj(3, 3);
    if (!(sigma > 0)) continue;
    const Eigen::Matrix<double, 3, 4> z = fg.c.middleCols<4>(4 * j) - AG(s, *a, j) + a->middleCols<4>(4 * j) * gjj;
    const Vector3d sv = gjj.block<3, 1>(0, 3);
    const Matrix3d m = z.leftCols<3>() - z.col(3) * sv.transpose() / sigma;
    const Matrix3d r = internal::NearestRotation(m);
    a->block<3, 3>(0, 4 * j) = r;
    a->col(4 * j + 3) = (z.col(3) - r * sv) / sigma;
  }
}

// Levenberg–Marquardt in Gram form over the free bones (rotation increment R <- exp(ω) R, translation
// increment): the Gauss–Newton Hessian and gradient follow from G, A and C alone. With u_c the columns
// of R_j, N = R_j G3 R_kᵀ (G3 the 3 x 3 corner of block G_jk), g = G_jk's last column and h its last row:
//   H_jk = [ tr(N) I − Nᵀ   [R_j g]× ;  −[R_k h]×   G_jk(3,3) I ],
//   grad_j = [ Σ_c u_c × m_c ; m_3 ],  m = (A G − C)_j.
int GramRefine(const Shared& s, const FrameGram& fg, int max_iterations, GramA* a) {
  int nfree = 0;
  const std::vector<int> block = FreeBlocks(s, &nfree);
  if (nfree == 0) return 0;
  const int np = 6 * nfree;
  double cost = GramError(s, fg, *a);
  double mu = 1e-8;
  int iterations = 0;
  MatrixXd h(np, np);
  VectorXd g(np);
  GramA trial;
  for (int it = 0; it < max_iterations; ++it) {
    ++iterations;
    h.setZero();
    for (int j = 0; j < s.nj; ++j) {
      if (block[j] < 0) continue;
      const Eigen::Matrix<double, 3, 4> m = AG(s, *a, j) - fg.c.middleCols<4>(4 * j);
      const Matrix3d rj = a->block<3, 3>(0, 4 * j);
      Vector3d gw = Vector3d::Zero();
      for (int c = 0; c < 3; ++c) gw += rj.col(c).cross(m.col(c));
      g.segment<3>(6 * block[j]) = gw;
      g.segment<3>(6 * block[j] + 3) = m.col(3);
      for (int k : s.coupled[j]) {
        if (block[k] < 0) continue;
        const Eigen::Matrix4d gjk = s.gram.block<4, 4>(4 * j, 4 * k);
        const Matrix3d rk = a->block<3, 3>(0, 4 * k);
        const Matrix3d n = rj * gjk.topLeftCorner<3, 3>() * rk.transpose();
        auto hb = h.block<6, 6>(6 * block[j], 6 * block[k]);
        hb.topLeftCorner<3, 3>() = n.trace() * Matrix3d::Identity() - n.transpose();
        hb.topRightCorner<3, 3>() = Hat(rj * gjk.block<3, 1>(0, 3));
        hb.bottomLeftCorner<3, 3>() = -Hat(rk * gjk.block<1, 3>(3, 0).transpose());
        hb.bottomRightCorner<3, 3>() = gjk(3, 3) * Matrix3d::Identity();
      }
    }
    const double dmax = std::max(h.diagonal().maxCoeff(), 1e-300);
    bool accepted = false;
    while (!accepted) {
      MatrixXd hd = h;
      hd.diagonal() += mu * (h.diagonal().array() + 1e-12 * dmax).matrix();
      const VectorXd delta = -hd.ldlt().solve(g);
      trial = *a;
      for (int j = 0; j < s.nj; ++j) {
        if (block[j] < 0) continue;
        Bone b;
        b.r = a->block<3, 3>(0, 4 * j);
        b.t = a->col(4 * j + 3);
        const Bone p = Perturbed(b, delta.segment<6>(6 * block[j]));
        trial.block<3, 3>(0, 4 * j) = p.r;
        trial.col(4 * j + 3) = p.t;
      }
      const double trial_cost = GramError(s, fg, trial);
      if (delta.allFinite() && trial_cost < cost) {
        const double decrease = cost - trial_cost;
        *a = trial;
        cost = trial_cost;
        mu = std::max(mu / 10, 1e-12);
        accepted = true;
        // The Gram form's cost carries rounding of about 1e-16 S: below that, decreases are noise.
        if (decrease <= 1e-14 * cost || decrease <= 1e-15 * fg.s || delta.cwiseAbs().maxCoeff() < 1e-14) return iterations;
      } else {
        mu *= 10;
        if (mu > 1e8) return iterations;
      }
    }
  }
  return iterations;
}

int RefineOnCeres(const Shared& s, const Points3d& obs, std::vector<Bone>* bones, std::string* termination) {
  std::vector<Matrix3d> r(s.nj);
  std::vector<Vector3d> t(s.nj);
  for (int j = 0; j < s.nj; ++j) { r[j] = (*bones)[j].r; t[j] = (*bones)[j].t; }
  fit_internal::CeresTransformFrame frame;
  frame.rest = s.p->rest;
  frame.weights = s.p->weights;
  frame.observed = &obs;
  frame.confidence = s.p->confidence;
  frame.free = s.free;
  frame.method = s.o->method;
  frame.max_iterations = s.o->max_refine_iterations;
  const fit_internal::CeresTransformResult result = fit_internal::RefineTransformsWithCeres(frame, &r, &t);
  for (int j = 0; j < s.nj; ++j) { (*bones)[j].r = r[j]; (*bones)[j].t = t[j]; }
  *termination = result.termination;
  return result.iterations;
}

FrameResult FitFrame(const Shared& s, int f, std::vector<Bone>* bones_out) {
  FrameResult res;
  const Points3d& obs = s.p->frames[f];
  const bool dqs = s.o->method == SkinningMethod::kDqs;
  std::vector<Bone>& bones = *bones_out;
  bones.assign(s.nj, Bone());
  std::vector<Vector3d> pts, tgt;
  std::vector<double> cw;
  auto gather = [&](int j) {
    pts.clear();
    tgt.clear();
    cw.clear();
    for (const auto& [v, wv] : s.bone_vertices[j]) {
      pts.push_back(Rest(s, v));
      tgt.push_back(obs.row(v).transpose());
      cw.push_back(s.Confidence(v) * wv);
    }
  };
  for (int j = 0; j < s.nj; ++j) {
    if (!s.p->initial.empty()) {
      const Affine3<double>& m = s.p->initial[f][j];
      bones[j].r = internal::NearestRotation(m.linear());
      bones[j].t = m.translation();
    } else if (!s.bone_vertices[j].empty()) {  // rigid attachment of the bone's vertices
      gather(j);
      internal::WeightedKabsch(pts, tgt, cw, &bones[j].r, &bones[j].t);
    }
  }
  // SSDR sweeps (LBS model) and, for LBS, the refinement: in Gram form (Shared::gram).
  const FrameGram fg = MakeFrameGram(s, obs);
  GramA a;
  ToCentred(s, fg, bones, &a);
  double prev = GramError(s, fg, a);
  // The start's error: in Gram form for LBS (unweighted only when every confidence is 1).
  res.error_before = !dqs && s.p->confidence.empty() ? std::max(prev, 0.0) : FrameError(s, obs, bones, dqs, nullptr, false);
  for (int sweep = 0; sweep < s.o->max_sweeps; ++sweep) {
    GramSweep(s, fg, &a);
    ++res.sweeps;
    const double e = GramError(s, fg, a);
    if (prev - e <= s.o->sweep_tolerance * prev) break;
    prev = e;
  }
  const bool refine = s.o->refine && s.nj <= kMaxRefineJoints;
  const bool on_ceres = s.o->backend == FitBackend::kCeres;
  if (refine && !dqs && !on_ceres) res.refine_iterations = GramRefine(s, fg, s.o->max_refine_iterations, &a);
  FromCentred(s, fg, a, &bones);
  if (refine && on_ceres) {
    res.refine_iterations = RefineOnCeres(s, obs, &bones, &res.ceres_termination);
  } else if (refine && dqs) {
    const double scale = internal::BoundingBoxDiagonal(*s.p->rest);
    res.refine_iterations = RefineDqs(s, obs, scale > 0 ? scale : 1.0, &bones);
  }
  res.error_after = FrameError(s, obs, bones, dqs, &res.max_error, false);
  return res;
}

// "CONVERGENCE: 12, NO_CONVERGENCE: 1" over the frames, in order of first appearance; empty off Ceres.
std::string CeresTerminations(const std::vector<FrameResult>& results) {
  std::vector<std::pair<std::string, int>> counts;
  for (const FrameResult& r : results) {
    if (r.ceres_termination.empty()) continue;
    auto it = std::find_if(counts.begin(), counts.end(), [&](const auto& c) { return c.first == r.ceres_termination; });
    if (it == counts.end()) counts.push_back({r.ceres_termination, 1}); else ++it->second;
  }
  std::string out;
  for (const auto& [name, n] : counts) out += (out.empty() ? "" : ", ") + name + ": " + std::to_string(n);
  return out;
}

}  // namespace

Status ValidateTransformFit(const TransformFitProblem& p, const TransformFitOptions& o) {
  if (p.rest == nullptr || p.rest->rows() == 0) return InvalidArgument(Prefix() + "the rest mesh has no vertices");
  const int nv = static_cast<int>(p.rest->rows());
  if (const int bad = internal::FirstNonFiniteRow(*p.rest); bad >= 0) {
    return InvalidArgument(Prefix() + "vertex " + std::to_string(bad) + ": rest position " +
                           internal::PointString(p.rest->row(bad).transpose()) + " is not finite");
  }
  if (p.weights == nullptr) return InvalidArgument(Prefix() + "no weights");
  if (p.weights->num_vertices() != nv) {
    return InvalidArgument(Prefix() + "weights have " + std::to_string(p.weights->num_vertices()) +
                           " vertices; the rest mesh has " + std::to_string(nv));
  }
  RIGSOLVE_RETURN_IF_ERROR(internal::CheckFrames(p.frames, nv, "FitTransforms"));
  RIGSOLVE_RETURN_IF_ERROR(internal::CheckConfidence(p.confidence, nv, "FitTransforms"));
  if (p.num_joints < 0) return InvalidArgument(Prefix() + "num_joints is negative");
  if (p.num_joints > 0 && !p.initial.empty() && static_cast<int>(p.initial[0].size()) != p.num_joints) {
    return InvalidArgument(Prefix() + "num_joints is " + std::to_string(p.num_joints) + " but initial has " +
                           std::to_string(p.initial[0].size()) + " matrices per frame");
  }
  if (p.weights->influences < 1) return InvalidArgument(Prefix() + "weights have no influences");
  const int nj = JointCount(p);
  if (nj < 1) return InvalidArgument(Prefix() + "no joint has weight");
  {
    Status s = p.weights->Validate(nj);
    if (!s.ok()) return InvalidArgument(s.WithContext("FitTransforms: weights").message());
  }
  if (!p.initial.empty()) {
    if (p.initial.size() != p.frames.size()) {
      return InvalidArgument(Prefix() + std::to_string(p.initial.size()) + " frames of initial transforms for " +
                             std::to_string(p.frames.size()) + " observed frames");
    }
    for (size_t f = 0; f < p.initial.size(); ++f) {
      if (static_cast<int>(p.initial[f].size()) != nj) {
        return InvalidArgument(Prefix() + "initial frame " + std::to_string(f) + " has " +
                               std::to_string(p.initial[f].size()) + " matrices; expected " + std::to_string(nj));
      }
      if (!internal::AllFinite(p.initial[f])) {
        return InvalidArgument(Prefix() + "initial frame " + std::to_string(f) + " holds a non-finite matrix");
      }
    }
  }
  if (!p.locked_joints.empty()) {
    if (static_cast<int>(p.locked_joints.size()) != nj) {
      return InvalidArgument(Prefix() + "locked_joints has " + std::to_string(p.locked_joints.size()) +
                             " entries for " + std::to_string(nj) + " joints");
    }
    if (p.initial.empty()) return InvalidArgument(Prefix() + "locked_joints needs initial transforms");
  }
  if (o.backend != FitBackend::kBuiltin && o.backend != FitBackend::kCeres) return InvalidArgument(Prefix() + "backend must be builtin or ceres");
  if (o.method != SkinningMethod::kLbs && o.method != SkinningMethod::kDqs) {
    return InvalidArgument(Prefix() + "method " + SkinningMethodName(o.method) + " is not supported (lbs or dqs)");
  }
  if (o.max_sweeps < 0) return InvalidArgument(Prefix() + "max_sweeps is negative");
  if (o.max_refine_iterations < 1) return InvalidArgument(Prefix() + "max_refine_iterations must be >= 1");
  if (o.num_threads < 1) return InvalidArgument(Prefix() + "num_threads must be >= 1");
  if (!std::isfinite(o.sweep_tolerance) || o.sweep_tolerance < 0) {
    return InvalidArgument(Prefix() + "sweep_tolerance is not a finite value >= 0");
  }
  return Status::Ok();
}

Status FitTransforms(const TransformFitProblem& problem, const TransformFitOptions& options,
                     std::vector<std::vector<Affine3<double>>>* transforms, TransformFitReport* report) {
  const auto t0 = std::chrono::steady_clock::now();
  TransformFitReport local;
  TransformFitReport& rep = report != nullptr ? *report : local;
  rep = TransformFitReport();
  auto finish = [&](Status s) {
    rep.status = s;
    rep.time_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return s;
  };
  if (transforms == nullptr) return finish(InvalidArgument(Prefix() + "transforms output is null"));
  RIGSOLVE_RETURN_IF_ERROR(finish(ValidateTransformFit(problem, options)));

  Shared s;
  s.p = &problem;
  s.o = &options;
  s.nv = static_cast<int>(problem.rest->rows());
  s.nj = JointCount(problem);
  s.k = problem.weights->influences;
  s.bone_vertices.resize(s.nj);
  const SkinWeights& w = *problem.weights;
  for (int v = 0; v < s.nv; ++v) {
    for (int i = 0; i < s.k; ++i) {
      const float wi = w.weight(v, i);
      if (wi > 0) s.bone_vertices[w.joint(v, i)].emplace_back(v, wi);
    }
  }
  s.free.assign(s.nj, 0);
  for (int j = 0; j < s.nj; ++j) {
    const bool locked = !problem.locked_joints.empty() && problem.locked_joints[j] != 0;
    s.free[j] = !s.bone_vertices[j].empty() && !locked;
    rep.num_unsupported_joints += s.bone_vertices[j].empty();
  }
  {  // The Gram matrix and its coupling (Shared::gram).
    double csum = 0;
    for (int v = 0; v < s.nv; ++v) {
      csum += s.Confidence(v);
      s.p0 += s.Confidence(v) * Rest(s, v);
    }
    if (csum > 0) s.p0 /= csum;
    s.gram.setZero(4 * s.nj, 4 * s.nj);
    std::vector<uint8_t> pair(static_cast<size_t>(s.nj) * s.nj, 0);
    for (int v = 0; v < s.nv; ++v) {
      const double c = s.Confidence(v);
      Eigen::Vector4d x;
      x << Rest(s, v) - s.p0, 1.0;
      const Eigen::Matrix4d xx = c * x * x.transpose();
      for (int a = 0; a < s.k; ++a) {
        const double wa = w.weight(v, a);
        if (!(wa > 0)) continue;
        for (int b = 0; b < s.k; ++b) {
          const double wb = w.weight(v, b);
          if (!(wb > 0)) continue;
          const int ja = w.joint(v, a), jb = w.joint(v, b);
          s.gram.block<4, 4>(4 * ja, 4 * jb) += (wa * wb) * xx;
          pair[static_cast<size_t>(ja) * s.nj + jb] = 1;
        }
      }
    }
    s.coupled.resize(s.nj);
    for (int j = 0; j < s.nj; ++j) {
      for (int k = 0; k < s.nj; ++k) {
        if (pair[static_cast<size_t>(j) * s.nj + k]) s.coupled[j].push_back(k);
      }
    }
  }
  const int nf = static_cast<int>(problem.frames.size());
  std::vector<std::vector<Bone>> bones(nf);
  std::vector<FrameResult> results(nf);
  internal::StagedLoop loop(options.runner, options.num_threads, &options.progress, nf);
  if (!loop.ForEach(nf, 1.0, [&](int f) { results[f] = FitFrame(s, f, &bones[f]); })) {
    return finish(Status(StatusCode::kFailedPrecondition, Prefix() + "cancelled by the progress callback"));
  }
  transforms->assign(nf, std::vector<Affine3<double>>(s.nj));
  double before = 0, after = 0;
  rep.frame_rmse.resize(nf);
  for (int f = 0; f < nf; ++f) {
    for (int j = 0; j < s.nj; ++j) {
      const bool locked = !problem.locked_joints.empty() && problem.locked_joints[j] != 0;
      (*transforms)[f][j] = locked ? problem.initial[f][j] : bones[f][j].Affine();
    }
    before += results[f].error_before;
    after += results[f].error_after;
    rep.frame_rmse[f] = std::sqrt(results[f].error_after / s.nv);
    rep.max_error = std::max(rep.max_error, results[f].max_error);
    rep.sweeps += results[f].sweeps;
    rep.refine_iterations += results[f].refine_iterations;
  }
  rep.ceres_terminations = CeresTerminations(results);
  rep.rmse_before = std::sqrt(before / (static_cast<double>(s.nv) * nf));
  rep.rmse_after = std::sqrt(after / (static_cast<double>(s.nv) * nf));
  return finish(Status::Ok());
}

}  // namespace rigsolve
