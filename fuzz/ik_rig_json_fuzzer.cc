// libFuzzer target: IkRigFromJson on arbitrary text over the 9-joint body of fuzz_body.h (the joint
// names the seeds use), then, for a rig that builds, a short IK solve with one position target per
// effector (a few iterations and a restart), checking that the pose stays finite. Any crash, leak,
// hang, sanitizer report or non-finite pose is a bug.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "fuzz_body.h"
#include "rigsolve/ik/ik_rig_json.h"
#include "rigsolve/ik/ik_solver.h"

namespace {

const rigsolve::Skeleton& FuzzSkeleton() {
  static const rigsolve::Skeleton skeleton = rigsolve::fuzz::MakeFuzzBody();
  return skeleton;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace rigsolve;
  const Skeleton& skeleton = FuzzSkeleton();
  Result<IkRig> rig = IkRigFromJson(skeleton, std::string(reinterpret_cast<const char*>(data), size));
  if (!rig.ok()) {
    if (rig.status().code() != StatusCode::kInvalidArgument || rig.status().message().empty()) __builtin_trap();
    return 0;
  }
  std::vector<IkTarget> targets;
  for (int e = 0; e < rig->num_effectors() && e < 4; ++e) {
    targets.push_back(IkTarget::Position(e, Eigen::Vector3d(0.3 * e, 1.2, 0.2)));
  }
  if (targets.empty()) return 0;
  IkSolverOptions options;
  options.max_iterations = 12;
  options.max_restarts = 1;
  options.max_iterations_per_attempt = 6;
  options.start = IkStart::kMidRange;
  Result<IkSolver> solver = IkSolver::Create(*rig, targets, options);
  if (!solver.ok()) return 0;
  Pose pose = RestPose(skeleton);
  IkReport report = solver->Solve(targets, &pose);
  for (const Transform<double>& t : pose.local) {
    if (!t.translation.allFinite() || !t.rotation.coeffs().allFinite()) __builtin_trap();
  }
  if (!std::isfinite(report.max_position_error)) __builtin_trap();
  return 0;
}
