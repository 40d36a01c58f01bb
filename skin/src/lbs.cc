#include "rigsolve/skin/lbs.h"

#include <string>

namespace rigsolve {

Status SkinLbs(std::span<const Affine3<double>> skinning, const Points3d& rest, const SkinWeights& weights,
               Points3d* out) {
  if (weights.num_vertices() != rest.rows()) {
    return InvalidArgument("mesh has " + std::to_string(rest.rows()) + " vertices but skin weights have " +
                           std::to_string(weights.num_vertices()));
  }
  RIGSOLVE_RETURN_IF_ERROR(weights.Validate(static_cast<int>(skinning.size())));
  out->resize(rest.rows(), 3);
  const int k = weights.influences;
  for (Eigen::Index v = 0; v < rest.rows(); ++v) {
    const size_t o = static_cast<size_t>(v) * k;
    out->row(v) = LbsPoint<double, float>(skinning, &weights.joints[o], &weights.weights[o], k,
                                          rest.row(v).transpose())
                      .transpose();
  }
  return Status::Ok();
}

}  // namespace rigsolve
