// What the fitting commands (fit-pose, fit-weights, decompose) share: loading a one-skin model and its
// observed frames, a progress bar on a terminal, the error map, comparing fitted weights with a file's,
// and writing JSON reports atomically.
#pragma once

#include <nlohmann/json.hpp>

#include <span>
#include <string>
#include <vector>

#include "rigsolve/io/gltf.h"
#include "rigsolve/io/mesh_sequence.h"
#include "rigsolve/rig/status.h"
#include "rigsolve/skin/skin_weights.h"

namespace rigsolve::cli {

// A model with exactly one skin, its skinned meshes gathered in the order fitting frames follow
// (io/mesh_sequence.h: the vertex order `rigsolve pose -o OUT.obj` writes).
struct FitModel {
  GltfDocument doc;
  SkinnedMeshSet mesh;
  const Skeleton& skeleton() const { return doc.skins[0].skeleton; }
};
// Fails (message starting with the file) when the file cannot be read, has no skin, more than one
// skin, or no mesh bound to it. Weights are renormalised (with one warning when some rows were not).
Result<FitModel> LoadFitModel(const std::string& path);

// The fitting commands' outputs checked before any work: OUT.glb and, when not empty, R.json
// (cli_util.h CheckOutputPath), neither of them one of `inputs`, and not the same path.
Status CheckOutputs(const std::string& glb, const std::string& report, const std::vector<std::string>& inputs);

// The frames that `frames` names (each a file or a pattern, io/mesh_sequence.h ReadMeshSequence), each
// with `vertices` rows; one line to stdout.
Result<MeshSequence> LoadFrames(const std::vector<std::string>& frames, int vertices);

// "fit-pose: frame 12/40 [=====>    ]" on stderr, redrawn in place, only when stderr is a terminal.
class ProgressBar {
 public:
  explicit ProgressBar(std::string label);
  ~ProgressBar();  // ends the line
  void Update(int done, int total, const std::string& detail = "");

 private:
  std::string label_;
  bool enabled_ = false;
  bool drawn_ = false;
};

// Per-vertex errors as colours for COLOR_0 (an error map a viewer shows): blue at 0, through green and
// yellow, to red at `scale` and beyond (scale <= 0: the largest error).
Points3d ErrorColors(std::span<const double> errors, double scale = 0);

// Fitted weights against reference weights (a model file's own), both V x k (any k each) over the same J
// joints, compared as dense V x J rows.
struct WeightComparison {
  double mean_abs_difference = 0;      // mean of |fitted − reference| over the V x J entries
  double max_abs_difference = 0;       // the largest of them
  double mean_row_l1 = 0;              // mean over vertices of Σ_j |fitted − reference| (0 .. 2)
  double same_dominant_fraction = 0;   // vertices whose largest weight is on the same joint (0 .. 1)
};
WeightComparison CompareWeights(const SkinWeights& fitted, const SkinWeights& reference, int num_joints);

// The output writer's losses (cli_util.h WriteGlbOutput) for a report: [{"code", "message"}, ...].
nlohmann::json LossesJson(const std::vector<Diagnostic>& losses);

// Writes `json` (2-space indented) to `path` atomically, refusing to overwrite any of `inputs`.
Status WriteJsonReport(const std::string& path, const std::vector<std::string>& inputs, const nlohmann::json& json);

}  // namespace rigsolve::cli
