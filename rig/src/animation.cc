#include "rigsolve/rig/animation.h"

#include <algorithm>
#include <array>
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
  for (const auto& c : morph_channels) if (!c.times.empty()) t = std::min(t, c.times.front());
  return std::isfinite(t) ? t : 0.0;
}

double Animation::EndTime() const {
  double t = -std::numeric_limits<double>::infinity();
  for (const auto& c : channels) if (!c.times.empty()) t = std::max(t, c.times.back());
  for (const auto& c : morph_channels) if (!c.times.empty()) t = std::max(t, c.times.back());
  return std::isfinite(t) ? t : 0.0;
}

namespace {

Status ValidateTimes(const std::vector<double>& times, const std::string& where) {
  if (times.empty()) return InvalidArgument(where + ": no keys");
  for (size_t k = 0; k < times.size(); ++k) {
    if (!std::isfinite(times[k])) return InvalidArgument(where + ": key time " + std::to_string(k) + " is not finite");
    if (k > 0 && !(times[k] > times[k - 1])) {
      return InvalidArgument(where + ": key times are not strictly increasing at key " + std::to_string(k));
    }
  }
  return Status::Ok();
}

size_t KeyValues(size_t keys, Interpolation interpolation) {
  return keys * (interpolation == Interpolation::kCubicSpline ? 3 : 1);
}

Status ValidateMorphChannel(const MorphWeightChannel& c, const std::string& where) {
  RIGSOLVE_RETURN_IF_ERROR(ValidateTimes(c.times, where));
  if (c.num_weights < 1) return InvalidArgument(where + ": num_weights must be at least 1");
  const size_t expected = KeyValues(c.times.size(), c.interpolation) * static_cast<size_t>(c.num_weights);
  if (c.values.size() != expected) {
    return InvalidArgument(where + ": " + std::to_string(c.values.size()) + " values for " + std::to_string(c.times.size()) +
                           " " + InterpolationName(c.interpolation) + " keys of " + std::to_string(c.num_weights) +
                           " weights (expected " + std::to_string(expected) + ")");
  }
  for (size_t k = 0; k < c.values.size(); ++k) {
    if (!std::isfinite(c.values[k])) return InvalidArgument(where + ": value " + std::to_string(k) + " is not finite");
  }
  return Status::Ok();
}

}  // namespace

Status Animation::Validate() const {
  for (size_t i = 0; i < morph_channels.size(); ++i) {
    RIGSOLVE_RETURN_IF_ERROR(ValidateMorphChannel(
        morph_channels[i], "animation '" + name + "' morph weight channel " + std::to_string(i)));
  }
  for (size_t i = 0; i < channels.size(); ++i) {
    const AnimationChannel& c = channels[i];
    const std::string where = "animation '" + name + "' channel " + std::to_string(i) + " (" +
                              ChannelPathName(c.path) + ")";
    RIGSOLVE_RETURN_IF_ERROR(ValidateTimes(c.times, where));
    const size_t expected = KeyValues(c.times.size(), c.interpolation);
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
// The four Hermite basis weights of v0, out0, v1 and in1 at s in [0, 1] for an interval dt long.
std::array<double, 4> HermiteBasis(double dt, double s) {
  const double s2 = s * s, s3 = s2 * s;
  return {2 * s3 - 3 * s2 + 1, (s3 - 2 * s2 + s) * dt, -2 * s3 + 3 * s2, (s3 - s2) * dt};
}

Eigen::Vector4d Hermite(const Eigen::Vector4d& v0, const Eigen::Vector4d& out0, const Eigen::Vector4d& in1,
                        const Eigen::Vector4d& v1, double dt, double s) {
  const std::array<double, 4> b = HermiteBasis(dt, s);
  return b[0] * v0 + b[1] * out0 + b[2] * v1 + b[3] * in1;
}

// The key interval [times[k], times[k+1]) holding t, and t's fraction s of it; precondition: t is
// strictly inside the key range.
std::pair<size_t, double> Interval(const std::vector<double>& times, double t) {
  const size_t k = static_cast<size_t>(std::upper_bound(times.begin(), times.end(), t) - times.begin()) - 1;
  return {k, (t - times[k]) / (times[k + 1] - times[k])};
}

Eigen::Vector4d SampleChannel(const AnimationChannel& c, double t) {
  const bool cubic = c.interpolation == Interpolation::kCubicSpline;
  auto value = [&](size_t k) -> const Eigen::Vector4d& { return c.values[cubic ? 3 * k + 1 : k]; };
  const size_t n = c.times.size();
  if (t <= c.times.front()) return value(0);
  if (t >= c.times.back()) return value(n - 1);
  const auto [k, s] = Interval(c.times, t);
  const double dt = c.times[k + 1] - c.times[k];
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

// Writes the N weights of channel c at time t into out (at most out.size() of them).
void SampleMorphChannel(const MorphWeightChannel& c, double t, std::span<double> out) {
  const size_t n = static_cast<size_t>(c.num_weights);
  const size_t m = std::min(n, out.size());
  const bool cubic = c.interpolation == Interpolation::kCubicSpline;
  // Key k's i-th part (cubic: 0 in-tangent, 1 value, 2 out-tangent), weight w.
  auto at = [&](size_t k, size_t part, size_t w) { return c.values[((cubic ? 3 * k + part : k) * n) + w]; };
  const size_t value_part = cubic ? 1 : 0;
  const size_t keys = c.times.size();
  if (t <= c.times.front() || t >= c.times.back()) {
    const size_t k = t <= c.times.front() ? 0 : keys - 1;
    for (size_t w = 0; w < m; ++w) out[w] = at(k, value_part, w);
    return;
  }
  const auto [k, s] = Interval(c.times, t);
  const std::array<double, 4> b = HermiteBasis(c.times[k + 1] - c.times[k], s);
  for (size_t w = 0; w < m; ++w) {
    switch (c.interpolation) {
      case Interpolation::kStep: out[w] = at(k, 0, w); break;
      case Interpolation::kLinear: out[w] = at(k, 0, w) * (1 - s) + at(k + 1, 0, w) * s; break;
      case Interpolation::kCubicSpline:
        out[w] = b[0] * at(k, 1, w) + b[1] * at(k, 2, w) + b[2] * at(k + 1, 1, w) + b[3] * at(k + 1, 0, w);
        break;
    }
  }
}

}  // namespace

bool SampleMorphWeights(const Animation& animation, int node, double t, std::span<double> weights) {
  const MorphWeightChannel* found = nullptr;
  for (const MorphWeightChannel& c : animation.morph_channels) {
    if (c.target == node && !c.times.empty()) found = &c;
  }
  if (found == nullptr) return false;
  SampleMorphChannel(*found, t, weights);
  return true;
}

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
