#include "rigsolve/fitting/robust_loss.h"

#include <cmath>
#include <cstdlib>

namespace rigsolve {

namespace {
constexpr RobustLoss::Type kTypes[] = {RobustLoss::kNone,   RobustLoss::kHuber,  RobustLoss::kCauchy,
                                       RobustLoss::kSoftL1, RobustLoss::kArctan, RobustLoss::kTukey};
}  // namespace

const char* RobustLossName(RobustLoss::Type type) {
  switch (type) {
    case RobustLoss::kNone: return "none";
    case RobustLoss::kHuber: return "huber";
    case RobustLoss::kCauchy: return "cauchy";
    case RobustLoss::kSoftL1: return "soft_l1";
    case RobustLoss::kArctan: return "arctan";
    case RobustLoss::kTukey: return "tukey";
  }
  return "unknown";
}

Result<RobustLoss> ParseRobustLoss(const std::string& text) {
  RobustLoss loss;
  if (text.empty() || text == "none") return loss;
  const size_t colon = text.find(':');
  const std::string name = text.substr(0, colon);
  bool known = false;
  for (RobustLoss::Type t : kTypes) {
    if (t != RobustLoss::kNone && name == RobustLossName(t)) { loss.type = t; known = true; }
  }
  if (!known) {
    return InvalidArgument("robust loss '" + text + "': expected none or NAME:SCALE with NAME huber, cauchy, soft_l1, arctan or tukey");
  }
  if (colon == std::string::npos) return InvalidArgument("robust loss '" + text + "': needs a scale, e.g. " + name + ":0.01");
  const std::string value = text.substr(colon + 1);
  char* end = nullptr;
  loss.scale = std::strtod(value.c_str(), &end);
  if (value.empty() || *end != '\0' || !(loss.scale > 0) || !std::isfinite(loss.scale)) {
    return InvalidArgument("robust loss '" + text + "': the scale must be a positive number (metres)");
  }
  return loss;
}

double RobustRho(const RobustLoss& loss, double s, double* derivative) {
  const double b = loss.scale * loss.scale;
  switch (loss.type) {
    case RobustLoss::kHuber:
      if (s <= b) { *derivative = 1; return s; }
      *derivative = loss.scale / std::sqrt(s);
      return 2 * loss.scale * std::sqrt(s) - b;
    case RobustLoss::kCauchy:
      *derivative = 1 / (1 + s / b);
      return b * std::log1p(s / b);
    case RobustLoss::kSoftL1: {
      const double root = std::sqrt(1 + s / b);
      *derivative = 1 / root;
      return 2 * b * (root - 1);
    }
    case RobustLoss::kArctan: {
      const double u = s / b;
      *derivative = 1 / (1 + u * u);
      return b * std::atan(u);
    }
    case RobustLoss::kTukey: {
      if (s > b) { *derivative = 0; return b / 3; }
      const double v = 1 - s / b;
      *derivative = v * v;
      return b / 3 * (1 - v * v * v);
    }
    case RobustLoss::kNone: break;
  }
  *derivative = 1;
  return s;
}

ceres::LossFunction* MakeCeresLoss(const RobustLoss& loss) {
  const double a = loss.scale;
  switch (loss.type) {
    case RobustLoss::kHuber: return new ceres::HuberLoss(a);
    case RobustLoss::kCauchy: return new ceres::CauchyLoss(a);
    case RobustLoss::kSoftL1: return new ceres::SoftLOneLoss(a);
    case RobustLoss::kArctan: return new ceres::ArctanLoss(a * a);
    case RobustLoss::kTukey: return new ceres::TukeyLoss(a);
    case RobustLoss::kNone: break;
  }
  return nullptr;
}

}  // namespace rigsolve
