// Robust losses for fits, as Ceres defines them, with the scale in metres.
//
//   Result<RobustLoss> loss = ParseRobustLoss("tukey:0.02");
//   double drho;
//   double rho = RobustRho(*loss, squared_error, &drho);        // the built-in solvers' ρ(s) and ρ'(s)
//   ceres::LossFunction* f = MakeCeresLoss(*loss);              // the same ρ for a ceres::Problem (null: none)
//
// ρ of a squared error s (metres²), a = scale (metres), b = a²; each is s near zero:
//   none     s
//   huber    s for s <= b, 2 a √s − b beyond                   (ceres::HuberLoss(a))
//   cauchy   b log(1 + s / b)                                  (ceres::CauchyLoss(a))
//   soft_l1  2 b (√(1 + s / b) − 1)                            (ceres::SoftLOneLoss(a))
//   arctan   b atan(s / b)                                     (ceres::ArctanLoss(b): saturates at b π / 2)
//   tukey    b / 3 (1 − (1 − s / b)³) for s <= b, b / 3 beyond (ceres::TukeyLoss(a): outliers count zero)
#pragma once

#include <ceres/loss_function.h>

#include <string>

#include "rigsolve/rig/status.h"

namespace rigsolve {

struct RobustLoss {
  enum Type { kNone, kHuber, kCauchy, kSoftL1, kArctan, kTukey };
  Type type = kNone;
  double scale = 0;  // metres, > 0 for every type but kNone
};
const char* RobustLossName(RobustLoss::Type type);  // "none", "huber", "cauchy", "soft_l1", "arctan", "tukey"

// "none", or NAME:SCALE with NAME one of the above and SCALE in metres, e.g. "huber:0.01".
Result<RobustLoss> ParseRobustLoss(const std::string& text);

// ρ(s) and ρ'(s) (into *derivative) for a squared error s >= 0.
double RobustRho(const RobustLoss& loss, double s, double* derivative);

// A new Ceres loss with the same ρ (the caller or a ceres::Problem owns it); null for kNone.
ceres::LossFunction* MakeCeresLoss(const RobustLoss& loss);

}  // namespace rigsolve
