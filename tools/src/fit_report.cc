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

Status CheckOutputs(const std::string& glb, const std::string& report, const std::vector<std::string>& inputs) {
  RIGSOLVE_RETURN_IF_ERROR(CheckOutputPath(glb, {".glb"}, inputs));
  if (report.empty()) return Status::Ok();
  if (report == glb) return InvalidArgument(report + ": --report names the output .glb");
  return CheckOutputPath(report, {}, inputs);
}

Result<MeshSequence> LoadFrames(const std::vector<std::string>& frames, int vertices) {
  Result<MeshSequence> seq = ReadMeshSequence(frames, vertices);
  if (!seq.ok()) return seq.status();
  const std::string named = frames.size() == 1 ? "matching '" + frames[0] + "'" : "named";
  std::printf("frames: %zu files %s, %d vertices each\n", seq->files.size(), named.c_str(), vertices);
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

WeightComparison CompareWeights(const SkinWeights& fitted, const SkinWeights& reference, int num_joints) {
  WeightComparison c;
  const int nv = fitted.num_vertices();
  if (nv == 0 || num_joints <= 0) return c;
  std::vector<double> a(num_joints), b(num_joints);
  auto dense = [num_joints](const SkinWeights& w, int v, std::vector<double>* row) {
    std::fill(row->begin(), row->end(), 0.0);
    for (int i = 0; i < w.influences; ++i) {
      if (w.joint(v, i) < num_joints) (*row)[w.joint(v, i)] += w.weight(v, i);
    }
    return static_cast<int>(std::max_element(row->begin(), row->end()) - row->begin());
  };
  double sum = 0;
  int same = 0;
  for (int v = 0; v < nv; ++v) {
    same += dense(fitted, v, &a) == dense(reference, v, &b);
    double row = 0;
    for (int j = 0; j < num_joints; ++j) {
      const double d = std::abs(a[j] - b[j]);
      row += d;
      c.max_abs_difference = std::max(c.max_abs_difference, d);
    }
    sum += row;
  }
  c.mean_row_l1 = sum / nv;
  c.mean_abs_difference = sum / (static_cast<double>(nv) * num_joints);
  c.same_dominant_fraction = static_cast<double>(same) / nv;
  return c;
}

nlohmann::json LossesJson(const std::vector<Diagnostic>& losses) {
  nlohmann::json out = nlohmann::json::array();
  for (const Diagnostic& d : losses) out.push_back({{"code", d.code}, {"message", d.message}});
  return out;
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
