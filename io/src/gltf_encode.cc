#include "gltf_encode.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <utility>

namespace rigsolve::io_internal {
namespace {

// Returns false when x is not finite as a float (NaN, Inf, or a finite double past float's range).
bool ToFloat(double x, float* out) {
  *out = static_cast<float>(x);
  return std::isfinite(*out);
}

template <typename T>
void SetBytes(const std::vector<T>& values, AccessorData* out) {
  out->bytes.resize(values.size() * sizeof(T));
  if (!values.empty()) std::memcpy(out->bytes.data(), values.data(), out->bytes.size());
}

// Float VEC3 vertex data (positions, normals, colours).
void SetVertexVec3(const std::vector<float>& xyz, AccessorData* out) {
  SetBytes(xyz, out);
  out->component_type = kFloat;
  out->components = 3;
  out->count = xyz.size() / 3;
  out->target = kArrayBuffer;
}

Status ToFloatRows(const Points3d& in, const char* what, std::vector<float>* out) {
  out->resize(static_cast<size_t>(in.rows()) * 3);
  for (Eigen::Index v = 0; v < in.rows(); ++v) {
    for (int c = 0; c < 3; ++c) {
      if (!ToFloat(in(v, c), &(*out)[static_cast<size_t>(v) * 3 + c])) {
        return InvalidArgument(std::string(what) + " of vertex " + std::to_string(v) + " is NaN, Inf or past float range");
      }
    }
  }
  return Status::Ok();
}

// The top `k` influences of one vertex: duplicates of a joint merged, sorted by weight (ties keep the
// earlier slot), renormalised so that their float sum is 1 as the validator adds it; unused slots get
// joint 0 and weight 0 (a non-zero joint with zero weight is a validator warning).
// `scratch` is reused across vertices so that packing allocates once per primitive.
Status PackVertexWeights(const SkinWeights& w, int v, int k, std::vector<std::pair<uint16_t, double>>* scratch,
                         uint16_t* joints, float* weights) {
  std::vector<std::pair<uint16_t, double>>& merged = *scratch;
  merged.clear();
  for (int i = 0; i < w.influences; ++i) {
    const float x = w.weight(v, i);
    if (x <= 0) continue;
    const uint16_t j = w.joint(v, i);
    auto it = std::find_if(merged.begin(), merged.end(), [j](const auto& e) { return e.first == j; });
    if (it == merged.end()) {
      merged.emplace_back(j, x);
    } else {
      it->second += x;
    }
  }
  if (merged.empty()) {
    return InvalidArgument("vertex " + std::to_string(v) + " has no non-zero weight (glTF needs weights summing to 1)");
  }
  std::stable_sort(merged.begin(), merged.end(), [](const auto& a, const auto& b) { return a.second > b.second; });
  if (static_cast<int>(merged.size()) > k) merged.resize(k);
  double sum = 0;
  for (const auto& e : merged) sum += e.second;
  std::fill(joints, joints + k, uint16_t{0});
  std::fill(weights, weights + k, 0.0f);
  for (size_t i = 0; i < merged.size(); ++i) {
    weights[i] = static_cast<float>(merged[i].second / sum);
    joints[i] = weights[i] > 0 ? merged[i].first : uint16_t{0};
  }
  // Put the float rounding residue on the largest weight (slot 0), summing in float as the validator does.
  float acc = 0.0f;
  for (int i = 0; i < k; ++i) acc += weights[i];
  weights[0] += 1.0f - acc;
  return Status::Ok();
}

}  // namespace

const char* AccessorTypeName(int components) {
  switch (components) {
    case 1: return "SCALAR";
    case 2: return "VEC2";
    case 3: return "VEC3";
    case 4: return "VEC4";
    case 16: return "MAT4";
  }
  return "SCALAR";
}

bool IsValidUtf8(const std::string& s) {
  size_t i = 0;
  const size_t n = s.size();
  while (i < n) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    int extra = 0;
    uint32_t cp = 0;
    if (c < 0x80) { ++i; continue; }
    if ((c & 0xE0) == 0xC0) { extra = 1; cp = c & 0x1F; }
    else if ((c & 0xF0) == 0xE0) { extra = 2; cp = c & 0x0F; }
    else if ((c & 0xF8) == 0xF0) { extra = 3; cp = c & 0x07; }
    else return false;
    if (i + extra >= n) return false;  // truncated sequence
    for (int k = 1; k <= extra; ++k) {
      const unsigned char d = static_cast<unsigned char>(s[i + k]);
      if ((d & 0xC0) != 0x80) return false;
      cp = (cp << 6) | (d & 0x3F);
    }
    // Overlong forms, surrogates and code points past U+10FFFF.
    if ((extra == 1 && cp < 0x80) || (extra == 2 && cp < 0x800) || (extra == 3 && cp < 0x10000) ||
        (cp >= 0xD800 && cp <= 0xDFFF) || cp > 0x10FFFF) {
      return false;
    }
    i += extra + 1;
  }
  return true;
}

Status CheckName(const std::string& name, const std::string& what) {
  if (!IsValidUtf8(name)) return InvalidArgument(what + ": name is not valid UTF-8");
  return Status::Ok();
}

Status EncodePositions(const Points3d& positions, AccessorData* out) {
  *out = AccessorData{};
  std::vector<float> xyz;
  RIGSOLVE_RETURN_IF_ERROR(ToFloatRows(positions, "position", &xyz));
  out->min.assign(3, std::numeric_limits<double>::infinity());
  out->max.assign(3, -std::numeric_limits<double>::infinity());
  for (size_t i = 0; i < xyz.size(); ++i) {
    out->min[i % 3] = std::min<double>(out->min[i % 3], xyz[i]);
    out->max[i % 3] = std::max<double>(out->max[i % 3], xyz[i]);
  }
  SetVertexVec3(xyz, out);
  return Status::Ok();
}

Status EncodeNormals(const Points3d& normals, Eigen::Index num_vertices, AccessorData* out) {
  *out = AccessorData{};
  if (normals.rows() != num_vertices) {
    return InvalidArgument(std::to_string(normals.rows()) + " normals for " + std::to_string(num_vertices) + " vertices");
  }
  std::vector<float> xyz(static_cast<size_t>(num_vertices) * 3);
  for (Eigen::Index v = 0; v < num_vertices; ++v) {
    const Vector3<double> n = normals.row(v).transpose();
    const double len = n.norm();
    if (!std::isfinite(len) || !(len > 1e-12)) {
      return InvalidArgument("normal of vertex " + std::to_string(v) + " is zero, NaN or Inf");
    }
    for (int c = 0; c < 3; ++c) xyz[static_cast<size_t>(v) * 3 + c] = static_cast<float>(n[c] / len);
  }
  SetVertexVec3(xyz, out);
  return Status::Ok();
}

Status EncodeColors(const Points3d& colors, Eigen::Index num_vertices, AccessorData* out) {
  *out = AccessorData{};
  if (colors.rows() != num_vertices) {
    return InvalidArgument(std::to_string(colors.rows()) + " colours for " + std::to_string(num_vertices) + " vertices");
  }
  std::vector<float> rgb(static_cast<size_t>(num_vertices) * 3);
  for (Eigen::Index v = 0; v < num_vertices; ++v) {
    for (int c = 0; c < 3; ++c) {
      const double x = colors(v, c);
      if (!(x >= 0 && x <= 1)) return InvalidArgument("colour of vertex " + std::to_string(v) + " is outside [0, 1]");
      rgb[static_cast<size_t>(v) * 3 + c] = static_cast<float>(x);
    }
  }
  SetVertexVec3(rgb, out);
  return Status::Ok();
}

Status EncodeIndices(const std::vector<uint32_t>& indices, size_t num_vertices, AccessorData* out) {
  *out = AccessorData{};
  if (indices.size() % 3 != 0) return InvalidArgument(std::to_string(indices.size()) + " indices, not a multiple of 3");
  for (size_t i = 0; i < indices.size(); ++i) {
    if (indices[i] >= num_vertices) {
      return OutOfRange("index " + std::to_string(i) + " is " + std::to_string(indices[i]) + ", past the " +
                        std::to_string(num_vertices) + " vertices");
    }
  }
  if (num_vertices <= 65535) {
    SetBytes(std::vector<uint16_t>(indices.begin(), indices.end()), out);
    out->component_type = kUnsignedShort;
  } else {
    SetBytes(indices, out);
    out->component_type = kUnsignedInt;
  }
  out->components = 1;
  out->count = indices.size();
  out->target = kElementArrayBuffer;
  return Status::Ok();
}

Status EncodeWeights(const SkinWeights& w, Eigen::Index num_vertices, int num_joints, int influence_sets,
                     const std::vector<int>& slot_of_joint, std::vector<AccessorData>* joint_sets,
                     std::vector<AccessorData>* weight_sets) {
  if (w.influences == 0 && w.weights.empty()) return InvalidArgument("skinned primitive has no weights");
  RIGSOLVE_RETURN_IF_ERROR(w.Validate(num_joints).WithContext("weights"));
  if (w.num_vertices() != num_vertices) {
    return InvalidArgument("weights have " + std::to_string(w.num_vertices()) + " vertices, positions " +
                           std::to_string(num_vertices));
  }
  const size_t nv = static_cast<size_t>(num_vertices);
  const int k = 4 * influence_sets;
  std::vector<uint16_t> joints(nv * k);
  std::vector<float> weights(nv * k);
  std::vector<std::pair<uint16_t, double>> scratch;
  for (size_t v = 0; v < nv; ++v) {
    RIGSOLVE_RETURN_IF_ERROR(PackVertexWeights(w, static_cast<int>(v), k, &scratch, &joints[v * k], &weights[v * k])
                                 .WithContext("weights"));
  }
  if (!slot_of_joint.empty()) {
    for (size_t i = 0; i < joints.size(); ++i) {
      if (weights[i] > 0) joints[i] = static_cast<uint16_t>(slot_of_joint.at(joints[i]));
    }
  }
  // Set n holds influences 4n .. 4n + 3 of every vertex.
  joint_sets->assign(influence_sets, {});
  weight_sets->assign(influence_sets, {});
  std::vector<uint16_t> set_joints(nv * 4);
  std::vector<float> set_weights(nv * 4);
  for (int set = 0; set < influence_sets; ++set) {
    for (size_t v = 0; v < nv; ++v) {
      for (int c = 0; c < 4; ++c) {
        set_joints[v * 4 + c] = joints[v * k + set * 4 + c];
        set_weights[v * 4 + c] = weights[v * k + set * 4 + c];
      }
    }
    AccessorData& j = (*joint_sets)[set];
    SetBytes(set_joints, &j);
    j.component_type = kUnsignedShort;
    AccessorData& x = (*weight_sets)[set];
    SetBytes(set_weights, &x);
    x.component_type = kFloat;
    for (AccessorData* a : {&j, &x}) {
      a->components = 4;
      a->count = nv;
      a->target = kArrayBuffer;
    }
  }
  return Status::Ok();
}

Status EncodeMatrices(const std::vector<Affine3<double>>& matrices, const std::string& what, AccessorData* out) {
  *out = AccessorData{};
  std::vector<float> m16(matrices.size() * 16);
  for (size_t j = 0; j < matrices.size(); ++j) {
    Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
    m.topRows<3>() = matrices[j].matrix();
    for (int c = 0; c < 16; ++c) {
      if (!ToFloat(m(c % 4, c / 4), &m16[j * 16 + c])) {
        return InvalidArgument(what + " " + std::to_string(j) + ": inverse bind matrix is past float range");
      }
    }
  }
  SetBytes(m16, out);
  out->component_type = kFloat;
  out->components = 16;
  out->count = matrices.size();
  out->target = 0;
  return Status::Ok();
}

namespace {

// Key times as a float SCALAR accessor with min / max: non-negative and still increasing as floats.
Status EncodeTimes(const std::vector<double>& key_times, AccessorData* out) {
  *out = AccessorData{};
  std::vector<float> times(key_times.size());
  for (size_t k = 0; k < key_times.size(); ++k) {
    if (!ToFloat(key_times[k], &times[k])) return InvalidArgument("key time " + std::to_string(k) + " is past float range");
    if (times[k] < 0) return InvalidArgument("key time " + std::to_string(k) + " is negative (glTF times are >= 0)");
    if (k > 0 && !(times[k] > times[k - 1])) {
      return InvalidArgument("key times " + std::to_string(k - 1) + " and " + std::to_string(k) +
                             " are equal once rounded to float");
    }
  }
  SetBytes(times, out);
  out->component_type = kFloat;
  out->components = 1;
  out->count = times.size();
  out->target = 0;
  if (!times.empty()) {
    out->min = {times.front()};
    out->max = {times.back()};
  }
  return Status::Ok();
}

}  // namespace

Status EncodeMorphChannel(const MorphWeightChannel& c, AccessorData* times_out, AccessorData* values_out,
                          Interpolation* interpolation) {
  RIGSOLVE_RETURN_IF_ERROR(EncodeTimes(c.times, times_out));
  *values_out = AccessorData{};
  std::vector<float> values(c.values.size());
  for (size_t i = 0; i < c.values.size(); ++i) {
    if (!ToFloat(c.values[i], &values[i])) return InvalidArgument("weight value " + std::to_string(i) + " is past float range");
  }
  *interpolation = c.interpolation;
  const size_t n = static_cast<size_t>(c.num_weights);
  if (c.interpolation == Interpolation::kCubicSpline && c.times.size() == 1) {
    values = std::vector<float>(values.begin() + static_cast<std::ptrdiff_t>(n), values.begin() + static_cast<std::ptrdiff_t>(2 * n));
    *interpolation = Interpolation::kStep;
  }
  SetBytes(values, values_out);
  values_out->component_type = kFloat;
  values_out->components = 1;
  values_out->count = values.size();
  values_out->target = 0;
  return Status::Ok();
}

Status EncodeDisplacements(const Points3d& displacements, Eigen::Index num_vertices, MorphAttribute attribute,
                           AccessorData* out) {
  if (displacements.rows() != num_vertices) {
    return InvalidArgument(std::to_string(displacements.rows()) + " displacements for " + std::to_string(num_vertices) + " vertices");
  }
  RIGSOLVE_RETURN_IF_ERROR(EncodePositions(displacements, out));
  if (attribute == MorphAttribute::kNormals) {
    out->min.clear();
    out->max.clear();
  }
  return Status::Ok();
}

Status EncodeChannel(const AnimationChannel& c, AccessorData* times_out, AccessorData* values_out,
                     Interpolation* interpolation) {
  RIGSOLVE_RETURN_IF_ERROR(EncodeTimes(c.times, times_out));
  *values_out = AccessorData{};
  const bool rotation = c.path == ChannelPath::kRotation;
  const bool cubic = c.interpolation == Interpolation::kCubicSpline;
  const int width = rotation ? 4 : 3;
  std::vector<float> values(c.values.size() * width);
  for (size_t k = 0; k < c.values.size(); ++k) {
    Eigen::Vector4d v = c.values[k];
    if (rotation && (!cubic || k % 3 == 1)) {
      // glTF requires unit quaternions; unit ones are kept bit-exact.
      const double norm = v.norm();
      if (!(norm > 1e-12)) return InvalidArgument("rotation key " + std::to_string(k) + " is a zero quaternion");
      if (std::abs(norm - 1) > 1e-6) v /= norm;
    }
    for (int i = 0; i < width; ++i) {
      if (!ToFloat(v[i], &values[k * width + i])) return InvalidArgument("key value " + std::to_string(k) + " is past float range");
    }
  }
  *interpolation = c.interpolation;
  if (cubic && c.times.size() == 1) {
    values.erase(values.begin() + 2 * width, values.end());
    values.erase(values.begin(), values.begin() + width);
    *interpolation = Interpolation::kStep;
  }
  SetBytes(values, values_out);
  values_out->component_type = kFloat;
  values_out->components = width;
  values_out->count = values.size() / width;
  values_out->target = 0;
  return Status::Ok();
}

}  // namespace rigsolve::io_internal
