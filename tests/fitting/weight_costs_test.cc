// The public weight-fit costs (weight_costs.h): the simplex manifold's invariants (Ceres' own matchers)
// and that Plus stays on the simplex; every weight residual (LBS, DQS, DQS with scaled joints, one frame
// and all frames) against ceres::GradientChecker and against the reference skinning templates.
#include <ceres/manifold_test_utils.h>
#include <gtest/gtest.h>

#include <random>

#include "common/gradient_check.h"
#include "common/test_rigs.h"
#include "rigsolve/fitting/weight_costs.h"
#include "rigsolve/skin/dqs.h"
#include "rigsolve/skin/lbs.h"

namespace rigsolve {
namespace {

using ceres::Vector;
using testing::ExpectGradientMatches;

// A random point inside the simplex, every entry at least `floor` before normalising.
Vector RandomRow(std::mt19937& rng, int n, double floor = 0.05) {
  std::uniform_real_distribution<double> u(floor, 1);
  Vector w(n);
  for (int i = 0; i < n; ++i) w(i) = u(rng);
  return w / w.sum();
}

TEST(SimplexManifoldValidity, InvariantsHold) {
  using namespace ceres;  // EXPECT_THAT_MANIFOLD_INVARIANTS_HOLD names its matchers unqualified
  std::mt19937 rng(1);
  std::normal_distribution<double> n01(0, 1);
  for (int n = 2; n <= 6; ++n) {
    for (int t = 0; t < 5; ++t) {
      const SimplexManifold manifold(n);
      const Vector x = RandomRow(rng, n), y = RandomRow(rng, n);
      Vector delta(n - 1);
      for (int i = 0; i < n - 1; ++i) delta(i) = 0.05 * n01(rng);
      EXPECT_THAT_MANIFOLD_INVARIANTS_HOLD(manifold, x, delta, y, 1e-9);
    }
  }
}

TEST(SimplexManifoldResult, PlusKeepsRowsOnTheSimplex) {
  std::mt19937 rng(2);
  std::normal_distribution<double> n01(0, 1);
  for (int t = 0; t < 200; ++t) {
    const int n = 2 + t % 7;
    const SimplexManifold manifold(n);
    Vector x = RandomRow(rng, n, 0.0);
    if (t % 3 == 0) x(t % n) = 0;  // on a face
    x /= x.sum();
    Vector delta(n - 1), out(n);
    for (int i = 0; i < n - 1; ++i) delta(i) = (t % 2 ? 3.0 : 0.1) * n01(rng);  // large steps too
    ASSERT_TRUE(manifold.Plus(x.data(), delta.data(), out.data()));
    EXPECT_GE(out.minCoeff(), 0.0);
    EXPECT_NEAR(out.sum(), 1.0, 1e-12);
    // The tangent directions are the simplex's: each column of the Jacobian sums to zero.
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> jac(n, n - 1);
    ASSERT_TRUE(manifold.PlusJacobian(x.data(), jac.data()));
    EXPECT_LT(jac.colwise().sum().cwiseAbs().maxCoeff(), 1e-12);
  }
}

struct CostCase {
  SkinningMethod method;
  bool scaled;
  const char* name;
};
class WeightVertexCosts : public ::testing::TestWithParam<CostCase> {};
INSTANTIATE_TEST_SUITE_P(Methods, WeightVertexCosts,
                         ::testing::Values(CostCase{SkinningMethod::kLbs, false, "lbs"},
                                           CostCase{SkinningMethod::kLbs, true, "lbs_scaled"},
                                           CostCase{SkinningMethod::kDqs, false, "dqs"},
                                           CostCase{SkinningMethod::kDqs, true, "dqs_scaled"}),
                         [](const auto& info) { return std::string(info.param.name); });

// Random skinning matrices (F x J), non-uniformly scaled when `scaled`.
std::vector<std::vector<Affine3<double>>> RandomSkinning(std::mt19937& rng, int frames, int joints, bool scaled) {
  std::vector<std::vector<Affine3<double>>> out(frames, std::vector<Affine3<double>>(joints));
  for (auto& frame : out) {
    for (Affine3<double>& m : frame) m = testing::RandomLocal(rng, scaled).ToAffine();
  }
  return out;
}

TEST_P(WeightVertexCosts, PassTheGradientCheckerAndMatchTheReferenceSkinning) {
  const CostCase cc = GetParam();
  std::mt19937 rng(3);
  const int nf = 5, nj = 7;
  const auto skinning = RandomSkinning(rng, nf, nj, cc.scaled);
  std::vector<JointRigidStretch<double>> splits;
  for (const auto& frame : skinning) {
    for (const Affine3<double>& m : frame) splits.push_back(SplitRigidStretch(m));
  }
  for (int t = 0; t < 10; ++t) {
    const std::vector<int> joints = {t % nj, (t + 2) % nj, (t + 5) % nj};
    const Eigen::Vector3d rest = testing::RandomVector(rng);
    Vector observed(3 * nf);
    for (int i = 0; i < observed.size(); ++i) observed(i) = std::normal_distribution<double>(0, 1)(rng);
    const double confidence = 0.5 + t;
    // All frames, then frame t % nf alone (its matrices and position).
    for (bool one_frame : {false, true}) {
      const int f0 = one_frame ? t % nf : 0, count = one_frame ? 1 : nf;
      const std::span<const double> obs(observed.data() + 3 * f0, 3 * count);
      Result<WeightVertexResidual> r =
          cc.method == SkinningMethod::kLbs
              ? WeightVertexResidual::Lbs(std::span(skinning).subspan(f0, count), joints, rest, obs, confidence)
              : WeightVertexResidual::Dqs(std::span(splits).subspan(f0 * nj, count * nj), nj, joints, rest, obs,
                                          confidence);
      ASSERT_TRUE(r.ok()) << r.status().message();
      Vector w = RandomRow(rng, 3);
      std::vector<double> residuals(r->num_residuals());
      ASSERT_TRUE(r->Evaluate(w.data(), residuals.data()));
      const uint16_t idx[3] = {static_cast<uint16_t>(joints[0]), static_cast<uint16_t>(joints[1]),
                               static_cast<uint16_t>(joints[2])};
      for (int f = 0; f < count; ++f) {
        const int g = f0 + f;
        const Eigen::Vector3d q =
            cc.method == SkinningMethod::kLbs
                ? LbsPoint<double, double>(skinning[g], idx, w.data(), 3, rest)
                : ApplyPoint(DqsVertexTransform<double, double>(std::span(splits).subspan(g * nj, nj), idx, w.data(), 3),
                             rest);
        for (int a = 0; a < 3; ++a) {
          EXPECT_NEAR(residuals[3 * f + a], std::sqrt(confidence) * (q(a) - observed(3 * g + a)), 1e-12);
        }
      }
      // Ridders from 1e-4 of the weight: from Ceres' default 1e-2 its extrapolation misses DQS's curvature
      // by up to 1 % (the Jets agree with central differences at 1e-6 to 1e-10).
      std::unique_ptr<ceres::CostFunction> cost(MakeWeightVertexCost(*r));
      ExpectGradientMatches(*cost, {w.data()}, 1e-6, std::string(cc.name) + (one_frame ? " one frame " : " all ") +
                                                         std::to_string(t), 1e-4);
    }
  }
}

TEST(WeightVertexCostsValidity, RejectsBadInput) {
  const std::vector<std::vector<Affine3<double>>> skinning(2, std::vector<Affine3<double>>(3, Affine3<double>::Identity()));
  const std::vector<double> obs(6, 0.0);
  const Eigen::Vector3d p(0, 1, 0);
  EXPECT_FALSE(WeightVertexResidual::Lbs(skinning, std::vector<int>{}, p, obs, 1).ok());
  EXPECT_FALSE(WeightVertexResidual::Lbs(skinning, std::vector<int>{0, 3}, p, obs, 1).ok());
  EXPECT_FALSE(WeightVertexResidual::Lbs(skinning, std::vector<int>{0, 1}, p, std::span(obs).first(3), 1).ok());
  EXPECT_FALSE(WeightVertexResidual::Lbs(skinning, std::vector<int>{0, 1}, p, obs, -1).ok());
  const std::vector<JointRigidStretch<double>> splits(6);
  EXPECT_FALSE(WeightVertexResidual::Dqs(std::span(splits).first(5), 3, std::vector<int>{0}, p, obs, 1).ok());
  EXPECT_TRUE(WeightVertexResidual::Dqs(splits, 3, std::vector<int>{0, 2}, p, obs, 1).ok());
}

}  // namespace
}  // namespace rigsolve
