// Decomposition of issue 6's generated sequences (tests/common/generated_sequences.h), LBS frames, the
// true bone count: RMSE below 0.01 % of the rest bounding-box diagonal with free bones; with the
// hierarchy, below 0.05 % and every child attached to its parent in every frame (drift 0 by
// construction). The figures are printed so that they can be quoted.
#include <gtest/gtest.h>

#include <cstdio>
#include <vector>

#include "common/generated_sequences.h"
#include "rigsolve/fitting/decompose.h"

namespace rigsolve {
namespace {

using testing::GeneratedSequence;
using testing::MakeSequence;
using testing::Params;
using testing::SequenceParams;
using testing::SequenceShape;

const char* ShapeName(SequenceShape s) { return s == SequenceShape::kTube ? "tube" : "creature"; }

DecomposeResult DecomposeSequence(const GeneratedSequence& g, bool hierarchy) {
  DecomposeProblem problem;
  problem.rest = &g.rest;
  problem.frames = g.frames;
  problem.triangles = g.triangles;
  DecomposeOptions o;
  o.num_bones = g.params.bones;
  o.hierarchy = hierarchy;
  DecomposeResult r;
  const Status s = Decompose(problem, o, &r);
  EXPECT_TRUE(s.ok()) << s.message();
  return r;
}

// The largest |T_parent c − T_child c| over frames and joints, c the child's rest joint position.
double MaxAttachmentGap(const DecomposeResult& r) {
  double gap = 0;
  for (const std::vector<Affine3<double>>& t : r.transforms) {
    for (int j = 0; j < r.skeleton.num_joints(); ++j) {
      const int p = r.skeleton.parent(j);
      if (p == kNoParent) continue;
      const Eigen::Vector3d c = r.bone_rest[j].translation();
      gap = std::max(gap, (t[p] * c - t[j] * c).norm());
    }
  }
  return gap;
}

TEST(DecomposeGenerated, LbsFramesWithTheTrueBoneCount) {
  if (testing::kSanitizedBuild) GTEST_SKIP() << "minutes under a sanitizer; the release build runs it";
  const std::vector<SequenceParams> cases = {
      Params(SequenceShape::kTube, 8, 3000, 50, 1),
      Params(SequenceShape::kCreature, 12, 4000, 50, 2),
      Params(SequenceShape::kCreature, 16, 4000, 60, 1),
  };
  for (const SequenceParams& p : cases) {
    const GeneratedSequence g = MakeSequence(p);
    const DecomposeResult r = DecomposeSequence(g, false);
    const double rel = r.report.rmse / g.diagonal;
    int alternations = 0;
    for (const DecomposeIteration& it : r.report.iterations) alternations += it.stage == "alternate";
    std::printf("[ decompose %-8s %2d bones, %5d vertices, %3d frames ] rmse %.2e of the diagonal (init %.2e), "
                "%d alternations, %d swaps, %d re-seeds, %.2f s\n",
                ShapeName(p.shape), p.bones, static_cast<int>(g.rest.rows()), p.frames, rel,
                r.report.rmse_init / g.diagonal, alternations,
                r.report.num_bone_swaps, r.report.num_reseeded, r.report.time_total);
    EXPECT_LT(rel, 1e-4) << ShapeName(p.shape) << " " << p.bones << " bones";
    EXPECT_EQ(r.report.num_bones_used, p.bones);
  }
}

TEST(DecomposeGenerated, HierarchyKeepsChildrenAttached) {
  if (testing::kSanitizedBuild) GTEST_SKIP() << "minutes under a sanitizer; the release build runs it";
  const SequenceParams p = Params(SequenceShape::kCreature, 8, 4000, 60, 1);
  const GeneratedSequence g = MakeSequence(p);
  const DecomposeResult r = DecomposeSequence(g, true);
  const double rel = r.report.rmse / g.diagonal;
  const double gap = MaxAttachmentGap(r);
  std::printf("[ decompose creature 8 bones, hierarchy ] rmse %.2e of the diagonal (free bones %.2e), drift of the "
              "free bones up to %.2e, after %.1e, %.2f s\n",
              rel, r.report.rmse_free / g.diagonal, r.report.max_joint_drift / g.diagonal, gap / g.diagonal,
              r.report.time_total);
  EXPECT_LT(rel, 5e-4);
  EXPECT_LT(gap, 1e-9 * g.diagonal);
  int roots = 0;
  for (int j = 0; j < r.skeleton.num_joints(); ++j) roots += r.skeleton.parent(j) == kNoParent;
  EXPECT_EQ(roots, 1);
}

}  // namespace
}  // namespace rigsolve
