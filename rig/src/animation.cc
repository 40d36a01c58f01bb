#include "rigsolve/rig/animation.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "rigsolve/rig/quaternion.h"

namespace rigsolve {

const char* ChannelPathName(ChannelPath path) {
  switch (path) {
    case ChannelPath::kTranslation: return "translation";
    case ChannelPath::kRotation: return "rotation";
    case ChannelPath::kScale: return "scale";
  }
  return "unknown";
}

const char* InterpolationName(Interpolation interpolation) {
  switch (interpolation) {
    case Interpolation::kStep: return "STEP";
    case Interpolation::kLinear: return "LINEAR";
    case Interpolation::kCubicSpline: return "CUBICSPLINE";
  }
  return "unknown";
}

double Animation::StartTime() const {
  double t = std::numeric_limits<double>::infinity();
  for (const auto& c : channels) if (!c.times.empty()) t = std::min(t, c.times.front());
  return std::isfinite(t) ? t : 0.0;
}

double Animation::EndTime() const {
  double t = -std::numeric_limits<double>::infinity();
  for (const auto& c : channels) if (!c.times.empty()) t = std::max(t, c.times.back());
  return std::isfinite(t) ? t : 0.0;
}

Status Animation::Validate() const {
  for (size_t i = 0; i < channels.size(); ++i) {
    const AnimationChannel& c = channels[i];
    const std::string where = "animation '" + name + "' channel " + std::to_string(i) + " (" +
                              ChannelPathName(c.path) + ")";
    if (c.times.empty()) return InvalidArgument(where + ": no keys");
    for (size_t k = 0; k < c.times.size(); ++k) {
      if (!std::isfinite(c.times[k])) return InvalidArgument(where + ": key time " + std::to_string(k) + " is not finite");
      if (k > 0 && !(c.times[k] > c.times[k - 1])) {
        return InvalidArgument(where + ": key times are not strictly increasing at key " + std::to_string(k));
      }
    }
    const size_t expected = c.times.size() * (c.interpolation == Interpolation::kCubicSpline ? 3 : 1);
    if (c.values.size() != expected) {
      return InvalidArgument(where + ": " + std::to_string(c.values.size()) + " values for " +
                             std::to_string(c.times.size()) + " " + InterpolationName(c.interpolation) +
                             " keys (expected " + std::to_string(expected) + ")");
    }
    for (size_t k = 0; k < c.values.size(); ++k) {
      if (!c.values[k].allFinite()) return InvalidArgument(where + ": value " + std::to_string(k) + " is not finite");
    }
  }
  return Status::Ok();
}

namespace {

// Hermite interpolation of one key interval, glTF appendix "Interpolation": tangents are per second, so
// they are scaled by the interval length.
Eigen::Vector4d Hermite(const Eigen::Vector4d& v0, const Eigen::Vector4d& out0, const Eigen::Vector4d& in1,
                        const Eigen::Vector4d& v1, double dt, double s) {
  const double s2 = s * s, s3 = s2 * s;
  return (2 * s3 - 3 * s2 + 1) * v0 + (s3 - 2 * s2 + s) * dt * out0 + (-2 * s3 + 3 * s2) * v1 +
         (s3 - s2) * dt * in1;
}

Eigen::Vector4d SampleChannel(const AnimationChannel& c, double t) {
  const bool cubic = c.interpolation == Interpolation::kCubicSpline;
  auto value = [&](size_t k) -> const Eigen::Vector4d& { return c.values[cubic ? 3 * k + 1 : k]; };
  const size_t n = c.times.size();
  if (t <= c.times.front()) return value(0);
  if (t >= c.times.back()) return value(n - 1);
  // The interval [times[k], times[k+1]) holding t.
  const size_t k = static_cast<size_t>(std::upper_bound(c.times.begin(), c.times.end(), t) - c.times.begin()) - 1;
  const double t0 = c.times[k], t1 = c.times[k + 1], dt = t1 - t0;
  const double s = (t - t0) / dt;
  switch (c.interpolation) {
    case Interpolation::kStep:
      return value(k);
    case Interpolation::kLinear:
      if (c.path == ChannelPath::kRotation) {
        // Keys are normalised first: files store them to a few digits, and slerp's angle assumes unit ends.
        return Slerp(Quaternion<double>(value(k)).normalized(), Quaternion<double>(value(k + 1)).normalized(), s).coeffs();
      }
      return value(k) * (1 - s) + value(k + 1) * s;
    case Interpolation::kCubicSpline: {
      Eigen::Vector4d v = Hermite(value(k), c.values[3 * k + 2], c.values[3 * (k + 1)], value(k + 1), dt, s);
      if (c.path == ChannelPath::kRotation) {
        const double norm = v.norm();
        v = norm > 0 ? Eigen::Vector4d(v / norm) : value(k);
      }
      return v;
    }
  }
  return value(k);
}

}  // namespace

void SampleAnimation(const Animation& animation, const Skeleton& skeleton, double t, Pose* pose) {
  for (const AnimationChannel& c : animation.channels) {
    const int j = skeleton.FindSource(c.target);
    if (j < 0 || c.times.empty()) continue;
    const Eigen::Vector4d v = SampleChannel(c, t);
    Transform<double>& local = pose->local[j];
    switch (c.path) {
      case ChannelPath::kTranslation: local.translation = v.head<3>(); break;
      case ChannelPath::kScale: local.scale = v.head<3>(); break;
      case ChannelPath::kRotation: {
        // Eigen's Quaternion coefficient vector is x, y, z, w, as glTF stores rotations.
        Quaternion<double> q(v);
        const double norm = q.norm();
        local.rotation = norm > 0 ? Quaternion<double>(q.coeffs() / norm) : Quaternion<double>::Identity();
        break;
      }
    }
  }
}

Result<Animation> AnimationFromPoses(const Skeleton& skeleton, std::span<const double> times,
                                     std::span<const Pose> poses, std::string name) {
  if (times.size() != poses.size()) {
    return InvalidArgument(std::to_string(times.size()) + " times for " + std::to_string(poses.size()) + " poses");
  }
  if (times.empty()) return InvalidArgument("no poses to animate");
  for (size_t k = 0; k < times.size(); ++k) {
    if (!std::isfinite(times[k]) || (k > 0 && !(times[k] > times[k - 1]))) {
      return InvalidArgument("pose times must be finite and strictly increasing (at pose " + std::to_string(k) + ")");
    }
    if (poses[k].num_joints() != skeleton.num_joints()) {
      return InvalidArgument("pose " + std::to_string(k) + " has " + std::to_string(poses[k].num_joints()) +
                             " joints; the skeleton has " + std::to_string(skeleton.num_joints()));
    }
  }
  Animation a;
  a.name = std::move(name);
  for (int j = 0; j < skeleton.num_joints(); ++j) {
    for (ChannelPath path : {ChannelPath::kTranslation, ChannelPath::kRotation, ChannelPath::kScale}) {
      AnimationChannel c;
      c.target = skeleton.source_index(j);
      c.path = path;
      c.interpolation = Interpolation::kLinear;
      c.times.assign(times.begin(), times.end());
      Eigen::Vector4d previous_q = Eigen::Vector4d::Zero();
      for (const Pose& p : poses) {
        const Transform<double>& l = p.local[j];
        Eigen::Vector4d v = Eigen::Vector4d::Zero();
        if (path == ChannelPath::kTranslation) v.head<3>() = l.translation;
        if (path == ChannelPath::kScale) v.head<3>() = l.scale;
        if (path == ChannelPath::kRotation) {
          v = l.rotation.normalized().coeffs();
          if (v.dot(previous_q) < 0) v = -v;  // keep keys on one hemisphere for smooth playback
          previous_q = v;
        }
        c.values.push_back(v);
      }
      a.channels.push_back(std::move(c));
    }
  }
  return a;
}

}  // namespace rigsolve
