// Private helpers shared by the weight and transform fits: input checks, and a deterministic parallel
// loop over items with progress and cancellation.
#pragma once

#include <algorithm>
#include <cmath>
#include <functional>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include <Eigen/SVD>

#include "rigsolve/rig/status.h"
#include "rigsolve/rig/types.h"
#include "rigsolve/skin/skinning_job.h"

namespace rigsolve::internal {

// The rotation R (det +1) maximising tr(Rᵀ m), for m a cross-covariance Σ c_i q_i p_iᵀ (Kabsch): the
// polar factor U Vᵀ of m's SVD, with the reflection guard U diag(1, 1, det(U Vᵀ)) Vᵀ, so that mirrored
// data give the best rotation, never a reflection.
inline Eigen::Matrix3d NearestRotation(const Eigen::Matrix3d& m) {
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(m, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Vector3d d(1, 1, (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1 : 1);
  return svd.matrixU() * d.asDiagonal() * svd.matrixV().transpose();
}

inline bool AllFinite(const Points3d& p) { return p.allFinite(); }
inline bool AllFinite(std::span<const Affine3<double>> m) {
  for (const Affine3<double>& a : m) {
    if (!a.matrix().allFinite()) return false;
  }
  return true;
}

// "(x, y, z)" of a point, for messages.
inline std::string PointString(const Eigen::Vector3d& p) {
  std::string s = "(";  // appended: g++ 12 warns falsely (-Wrestrict) on "literal" + std::string
  s += std::to_string(p.x()) + ", " + std::to_string(p.y()) + ", " + std::to_string(p.z()) + ")";
  return s;
}

// The first row of `p` that is not finite, or -1.
inline int FirstNonFiniteRow(const Points3d& p) {
  for (Eigen::Index i = 0; i < p.rows(); ++i) {
    if (!p.row(i).allFinite()) return static_cast<int>(i);
  }
  return -1;
}

// Checks the shared shape of a fit's observed frames: F >= 1 entries of V x 3, all finite.
inline Status CheckFrames(std::span<const Points3d> frames, int num_vertices, const char* what) {
  if (frames.empty()) return InvalidArgument(std::string(what) + ": no observed frames");
  for (size_t f = 0; f < frames.size(); ++f) {
    if (frames[f].rows() != num_vertices) {
      return InvalidArgument(std::string(what) + ": frame " + std::to_string(f) + " has " +
                             std::to_string(frames[f].rows()) + " vertices; the rest mesh has " +
                             std::to_string(num_vertices));
    }
    const int bad = FirstNonFiniteRow(frames[f]);
    if (bad >= 0) {
      return InvalidArgument(std::string(what) + ": frame " + std::to_string(f) + ", vertex " + std::to_string(bad) +
                             ": position " + PointString(frames[f].row(bad).transpose()) + " is not finite");
    }
  }
  return Status::Ok();
}

inline Status CheckConfidence(std::span<const double> confidence, int num_vertices, const char* what) {
  if (confidence.empty()) return Status::Ok();
  if (static_cast<int>(confidence.size()) != num_vertices) {
    return InvalidArgument(std::string(what) + ": confidence has " + std::to_string(confidence.size()) +
                           " values; expected one per vertex (" + std::to_string(num_vertices) + ")");
  }
  for (size_t v = 0; v < confidence.size(); ++v) {
    if (!std::isfinite(confidence[v]) || confidence[v] < 0) {
      return InvalidArgument(std::string(what) + ": vertex " + std::to_string(v) + ": confidence " +
                             std::to_string(confidence[v]) + " is not a finite value >= 0");
    }
  }
  return Status::Ok();
}

inline double BoundingBoxDiagonal(const Points3d& p) {
  if (p.rows() == 0) return 0;
  return (p.colwise().maxCoeff() - p.colwise().minCoeff()).norm();
}

// Runs fn(i) for i in [0, n) over a runner in fixed chunks (the result of each item must depend on i
// only, so any thread count gives the same answer). Between batches of chunks the progress callback is
// called on the calling thread with the fraction of `total` units done; it cancels by returning false.
class StagedLoop {
 public:
  StagedLoop(ParallelRunner* runner, int num_threads, const std::function<bool(double)>* progress, double total)
      : threads_(std::max(num_threads, 1)), progress_(progress), total_(std::max(total, 1e-300)) {
    if (runner != nullptr) {
      runner_ = runner;
    } else if (threads_ > 1) {
      own_ = std::make_unique<ThreadPool>(threads_);
      runner_ = own_.get();
    }
  }

  bool cancelled() const { return cancelled_; }

  // Returns false (and stops early) when cancelled. Each item counts `units` towards progress.
  template <typename Fn>
  bool ForEach(int n, double units, const Fn& fn) {
    if (cancelled_) return false;
    const int chunks = (n + kChunk - 1) / kChunk;
    const bool reports = progress_ != nullptr && *progress_;
    const int batch = reports ? std::max(threads_ * 4, 1) : std::max(chunks, 1);
    for (int first = 0; first < chunks; first += batch) {
      const int count = std::min(batch, chunks - first);
      RunChunks(n, first, count, fn);
      done_ += units * (std::min(n, (first + count) * kChunk) - first * kChunk);
      if (!Report()) return false;
    }
    return true;
  }

  // Runs fn(i) for every i in [0, n), cancelled or not, without progress calls.
  template <typename Fn>
  void RunAll(int n, const Fn& fn) {
    RunChunks(n, 0, (n + kChunk - 1) / kChunk, fn);
  }

  // Adds units without running anything (a skipped stage), reporting progress.
  bool Advance(double units) {
    if (cancelled_) return false;
    done_ += units;
    return Report();
  }

 private:
  static constexpr int kChunk = 32;

  template <typename Fn>
  void RunChunks(int n, int first, int count, const Fn& fn) {
    auto task = [&](int t) {
      const int begin = (first + t) * kChunk, end = std::min(n, begin + kChunk);
      for (int i = begin; i < end; ++i) fn(i);
    };
    if (runner_ != nullptr && count > 1) {
      runner_->ParallelFor(count, task);
    } else {
      for (int t = 0; t < count; ++t) task(t);
    }
  }

  bool Report() {
    if (progress_ == nullptr || !*progress_) return true;
    if (!(*progress_)(std::min(done_ / total_, 1.0))) cancelled_ = true;
    return !cancelled_;
  }

  int threads_;
  const std::function<bool(double)>* progress_;
  double total_;
  double done_ = 0;
  bool cancelled_ = false;
  ParallelRunner* runner_ = nullptr;
  std::unique_ptr<ThreadPool> own_;
};

}  // namespace rigsolve::internal
