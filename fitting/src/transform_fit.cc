// Transform fitting (see transform_fit.h): per frame, rigid-attachment Kabsch start, SSDR bone sweeps,
// then Levenberg–Marquardt over all bones (LBS analytic, DQS by central differences).
#include "rigsolve/fitting/transform_fit.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <string>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/SVD>

#include "rigsolve/skin/dqs.h"
#include "rigsolve/skin/rigid_stretch.h"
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
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(cov, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Vector3d d(1, 1, (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1 : 1);
  *r = svd.matrixU() * d.asDiagonal() * svd.matrixV().transpose();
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
  double Confidence(int v) const { return p->confidence.empty() ? 1.0 : p->confidence[v]; }
};

struct FrameResult {
  double error_before = 0, error_after = 0, max_error = 0;  // Σ |·|² and max |·| over vertices
  int sweeps = 0, refine_iterations = 0;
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

// Levenberg–Marquardt over the free bones' 6-vectors (rotation increment, translation increment).
int Refine(const Shared& s, const Points3d& obs, bool dqs, double scale, std::vector<Bone>* bones) {
  std::vector<int> block(s.nj, -1);
  int nfree = 0;
  for (int j = 0; j < s.nj; ++j) {
    if (s.free[j]) block[j] = nfree++;
  }
  if (nfree == 0) return 0;
  const int np = 6 * nfree;
  const SkinWeights& w = *s.p->weights;
  double cost = FrameError(s, obs, *bones, dqs, nullptr, true);
  double mu = -1;
  int iterations = 0;
  std::vector<JointRigidStretch<double>> splits(s.nj), local(s.k);
  std::vector<uint16_t> local_joints(s.k);
  for (int it = 0; it < s.o->max_refine_iterations; ++it) {
    ++iterations;
    MatrixXd h = MatrixXd::Zero(np, np);
    VectorXd g = VectorXd::Zero(np);
    if (dqs) {
      for (int j = 0; j < s.nj; ++j) splits[j] = Split((*bones)[j]);
    }
    Eigen::Matrix<double, 3, Eigen::Dynamic> jv(3, 6 * s.k);
    for (int v = 0; v < s.nv; ++v) {
      const double c = s.Confidence(v);
      if (c == 0) continue;
      const size_t base = static_cast<size_t>(v) * s.k;
      const Vector3d p = Rest(s, v);
      const Vector3d r = Skin(s, v, *bones, splits, dqs) - obs.row(v).transpose();
      jv.setZero();
      if (dqs) {
        for (int i = 0; i < s.k; ++i) {
          local[i] = splits[std::min<int>(w.joints[base + i], s.nj - 1)];
          local_joints[i] = static_cast<uint16_t>(i);
        }
      }
      for (int i = 0; i < s.k; ++i) {
        const int j = w.joints[base + i];
        const double wi = w.weights[base + i];
        if (!(wi > 0) || block[j] < 0) continue;
        if (!dqs) {
          jv.block<3, 3>(0, 6 * i) = -wi * Hat((*bones)[j].r * p);
          jv.block<3, 3>(0, 6 * i + 3) = wi * Matrix3d::Identity();
          continue;
        }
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
      const double trial_cost = FrameError(s, obs, trial, dqs, nullptr, true);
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

FrameResult FitFrame(const Shared& s, int f, std::vector<Bone>* bones_out) {
  FrameResult res;
  const Points3d& obs = s.p->frames[f];
  const SkinWeights& w = *s.p->weights;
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
      bones[j].r = PolarRotation<double>(m.linear());
      bones[j].t = m.translation();
    } else if (!s.bone_vertices[j].empty()) {  // rigid attachment of the bone's vertices
      gather(j);
      internal::WeightedKabsch(pts, tgt, cw, &bones[j].r, &bones[j].t);
    }
  }
  res.error_before = FrameError(s, obs, bones, dqs, nullptr, false);
  // SSDR sweeps (LBS model): each bone's exact update with the others' contributions subtracted.
  std::vector<Vector3d> pred(s.nv);
  for (int v = 0; v < s.nv; ++v) pred[v] = Skin(s, v, bones, {}, false);
  double prev = INFINITY;
  for (int sweep = 0; sweep < s.o->max_sweeps; ++sweep) {
    for (int j = 0; j < s.nj; ++j) {
      if (!s.free[j]) continue;
      pts.clear();
      tgt.clear();
      cw.clear();
      for (const auto& [v, wv] : s.bone_vertices[j]) {
        const Vector3d p = Rest(s, v);
        const Vector3d others = pred[v] - wv * (bones[j].r * p + bones[j].t);
        pts.push_back(p);
        tgt.push_back((obs.row(v).transpose() - others) / wv);
        cw.push_back(s.Confidence(v) * wv * wv);
      }
      Bone nb;
      if (!internal::WeightedKabsch(pts, tgt, cw, &nb.r, &nb.t)) continue;
      for (const auto& [v, wv] : s.bone_vertices[j]) {
        const Vector3d p = Rest(s, v);
        pred[v] += wv * ((nb.r * p + nb.t) - (bones[j].r * p + bones[j].t));
      }
      bones[j] = nb;
    }
    ++res.sweeps;
    double e = 0;
    for (int v = 0; v < s.nv; ++v) e += s.Confidence(v) * (pred[v] - obs.row(v).transpose()).squaredNorm();
    if (prev - e <= s.o->sweep_tolerance * prev) break;
    prev = e;
  }
  if (s.o->refine && s.nj <= kMaxRefineJoints) {
    const double scale = internal::BoundingBoxDiagonal(*s.p->rest);
    res.refine_iterations = Refine(s, obs, dqs, scale > 0 ? scale : 1.0, &bones);
  }
  (void)w;
  res.error_after = FrameError(s, obs, bones, dqs, &res.max_error, false);
  return res;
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
  rep.rmse_before = std::sqrt(before / (static_cast<double>(s.nv) * nf));
  rep.rmse_after = std::sqrt(after / (static_cast<double>(s.nv) * nf));
  return finish(Status::Ok());
}

}  // namespace rigsolve
