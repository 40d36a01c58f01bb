// Builds a two-joint skeleton, poses it and skins one vertex: uses rig/, skin/ and io/ from the install;
// then the README's Ceres problem from rigsolve's cost functions (fitting/pose_costs.h), which needs
// Ceres to come with find_package(rigsolve).
#include <ceres/ceres.h>

#include <iostream>

#include "rigsolve/fitting/pose_costs.h"
#include "rigsolve/io/gltf.h"
#include "rigsolve/rig/fk.h"
#include "rigsolve/skin/lbs.h"

namespace {

// A DQS-skinned vertex of a two-bone arm put on a target by Ceres, as README.md "Using the library" does.
bool CeresProblemFromRigsolveCosts(const rigsolve::Skeleton& skeleton) {
  rigsolve::IkRigDesc desc = rigsolve::IkRigDesc::AllLocked(skeleton);
  desc.joints[0] = rigsolve::JointModel::Ball();
  desc.joints[1] = rigsolve::JointModel::Hinge(Eigen::Vector3d::UnitZ(), -2.5, 2.5);
  rigsolve::Result<rigsolve::IkRig> rig = rigsolve::IkRig::Build(skeleton, desc);
  if (!rig.ok()) return false;
  rigsolve::Points3d rest(1, 3);
  rest << 0.1, 1.8, 0;
  rigsolve::SkinWeights weights = rigsolve::SkinWeights::Zeros(1, 2);
  weights.joint(0, 0) = 0; weights.weight(0, 0) = 0.3f;
  weights.joint(0, 1) = 1; weights.weight(0, 1) = 0.7f;
  rigsolve::PoseBlocks blocks = rigsolve::PoseBlocks::Create(*rig);
  auto x = blocks.SplitParams(rig->RestParams());  // one parameter block per moving joint
  const rigsolve::Pose rest_pose = rigsolve::RestPose(skeleton);
  auto tip = rigsolve::SkinnedPoint::ForVertex(blocks, rest_pose, rigsolve::SkinningMethod::kDqs, rest, weights, 0);
  if (!tip.ok()) return false;
  // A reachable target: where the vertex goes with the shoulder turned and the elbow bent.
  std::vector<std::vector<double>> known = {{0.3, -0.2, 0.4}, {1.1}};
  const double* known_blocks[2] = {known[0].data(), known[1].data()};
  Eigen::Vector3d target;
  (*tip)(known_blocks, &target);

  ceres::Problem problem;
  problem.AddResidualBlock(rigsolve::MakeSkinnedPointCost(*tip, target), new ceres::HuberLoss(0.1), blocks.Pointers(tip->blocks(), x));
  blocks.SetBounds(&problem, x);  // the rig's joint limits as box bounds
  ceres::Solver::Options options;
  ceres::Solver::Summary summary;
  ceres::Solve(options, &problem, &summary);
  const rigsolve::Pose pose = blocks.ToPose(x, rest_pose);

  // The vertex under the solved pose, by the plain skinning loop.
  std::vector<rigsolve::Affine3<double>> model(2), skinning(2);
  rigsolve::LocalToModel<double>(skeleton, pose.local, model);
  rigsolve::SkinningMatrices<double>(skeleton, model, skinning);
  rigsolve::SkinMeshInput in;
  in.method = rigsolve::SkinningMethod::kDqs;
  in.skinning = skinning;
  in.rest = &rest;
  in.weights = &weights;
  rigsolve::Points3d posed, normals;
  if (!rigsolve::SkinMesh(in, &posed, &normals).ok()) return false;
  const Eigen::Vector3d p = posed.row(0).transpose();
  std::cout << "consumer: ceres put the vertex " << (p - target).norm() << " m from its target (" << summary.BriefReport() << ")\n";
  return (p - target).norm() < 1e-6;
}

}  // namespace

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
  const bool ceres_ok = CeresProblemFromRigsolveCosts(*s);
  return (p - Eigen::Vector3d(1, 1, 0)).norm() < 1e-12 && io_ok && ceres_ok ? 0 : 1;
}
