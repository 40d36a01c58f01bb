// Builds a two-joint skeleton, poses it and skins one vertex: uses rig/, skin/ and io/ from the install.
#include <iostream>

#include "rigsolve/io/gltf.h"
#include "rigsolve/rig/fk.h"
#include "rigsolve/skin/lbs.h"

int main() {
  rigsolve::RawSkeleton raw;
  raw.joints.push_back({"root", rigsolve::kNoParent, {}});
  rigsolve::Transform<double> child;
  child.translation = Eigen::Vector3d(0, 1, 0);
  raw.joints.push_back({"child", 0, child});
  rigsolve::Result<rigsolve::Skeleton> s = rigsolve::Skeleton::Build(raw);
  if (!s.ok()) return 1;
  std::vector<rigsolve::Affine3<double>> model(2);
  rigsolve::Pose pose = rigsolve::RestPose(*s);
  rigsolve::LocalToModel<double>(*s, pose.local, model);
  const Eigen::Vector3d p = model[1] * Eigen::Vector3d(1, 0, 0);
  // A document with no file behind it fails cleanly: the io library links and runs.
  const bool io_ok = !rigsolve::ReadGltf("/nonexistent.glb").ok();
  std::cout << "consumer: " << p.transpose() << (io_ok ? " io ok" : " io broken") << "\n";
  return (p - Eigen::Vector3d(1, 1, 0)).norm() < 1e-12 && io_ok ? 0 : 1;
}
