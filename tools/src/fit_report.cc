#include "fit_report.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>

#include "cli_util.h"

namespace rigsolve::cli {

Result<FitModel> LoadFitModel(const std::string& path) {
  Result<GltfDocument> doc = ReadGltf(path);
  if (!doc.ok()) return doc.status();  // the reader's message starts with the file
  if (doc->skins.empty()) return InvalidArgument(path + ": has no skin to fit");
  if (doc->skins.size() > 1) {
    return Unimplemented(path + ": has " + std::to_string(doc->skins.size()) + " skins; the fitting commands take a model with one skin");
  }
  FitModel model;
  model.doc = std::move(doc).value();
  Result<SkinnedMeshSet> set = GatherSkinnedMeshes(model.doc, 0);
  if (!set.ok()) return Status(set.status().code(), path + ": " + set.status().message());
  model.mesh = std::move(set).value();
  const int renormalised = model.mesh.weights.SumStats().num_unnormalized;
  if (renormalised > 0) Warn(path + ": " + std::to_string(renormalised) + " vertices' weights do not sum to one; renormalised");
  model.mesh.weights.Normalize();
  return model;
}

Result<MeshSequence> LoadFrames(const std::string& pattern, int vertices) {
  Result<MeshSequence> seq = ReadMeshSequence(pattern, vertices);
  if (!seq.ok()) return seq.status();
  std::printf("frames: %zu files matching '%s', %d vertices each\n", seq->files.size(), pattern.c_str(), vertices);
  return seq;
}

ProgressBar::ProgressBar(std::string label) : label_(std::move(label)), enabled_(isatty(STDERR_FILENO) == 1) {}

ProgressBar::~ProgressBar() {
  if (drawn_) std::fputc('\n', stderr);
}

void ProgressBar::Update(int done, int total, const std::string& detail) {
  if (!enabled_ || total <= 0) return;
  constexpr int kWidth = 30;
  const int filled = static_cast<int>(static_cast<long long>(kWidth) * done / total);
  std::string bar(kWidth, ' ');
  for (int i = 0; i < filled; ++i) bar[i] = '=';
  if (filled < kWidth) bar[filled] = '>';
  std::fprintf(stderr, "\r%s %d/%d [%s] %s\x1b[K", label_.c_str(), done, total, bar.c_str(), detail.c_str());
  std::fflush(stderr);
  drawn_ = true;
}

Points3d ErrorColors(std::span<const double> errors, double scale) {
  if (!(scale > 0)) {
    scale = 0;
    for (double e : errors) if (std::isfinite(e)) scale = std::max(scale, e);
  }
  Points3d colors(static_cast<Eigen::Index>(errors.size()), 3);
  // A blue-cyan-green-yellow-red ramp, piecewise linear in four equal steps.
  static const double kRamp[5][3] = {{0, 0, 1}, {0, 1, 1}, {0, 1, 0}, {1, 1, 0}, {1, 0, 0}};
  for (size_t v = 0; v < errors.size(); ++v) {
    double t = scale > 0 && std::isfinite(errors[v]) ? std::clamp(errors[v] / scale, 0.0, 1.0) : (std::isfinite(errors[v]) ? 0.0 : 1.0);
    const int i = std::min(3, static_cast<int>(t * 4));
    const double u = t * 4 - i;
    for (int c = 0; c < 3; ++c) colors(static_cast<Eigen::Index>(v), c) = (1 - u) * kRamp[i][c] + u * kRamp[i + 1][c];
  }
  return colors;
}

Status WriteJsonReport(const std::string& path, const std::vector<std::string>& inputs, const nlohmann::json& json) {
  return WriteFileAtomically(path, inputs, [&](const std::string& temp) -> Status {
    std::ofstream out(temp);
    out << json.dump(2) << "\n";
    out.close();
    if (!out) return IoError(path + ": write failed");
    return Status::Ok();
  });
}

}  // namespace rigsolve::cli
