// The rigsolve command's subcommands: each has an options struct filled by main.cc's CLI11 parser and
// a Run function returning the process exit code (0 success, 1 bad input; usage errors never get here).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace rigsolve::cli {

struct InfoOptions {
  std::string file;
  bool json = false;
};
int RunInfo(const InfoOptions& options);

struct PoseOptions {
  std::string file;
  std::string animation;      // index or name; empty: the first animation when a time is given
  std::string time;           // "T"
  std::string times;          // "A:B:STEP"
  std::string method = "lbs";
  std::string output;         // OUT.obj or OUT.glb
  bool volume = false;        // print each closed primitive's posed / rest volume
};
int RunPose(const PoseOptions& options);

struct ConvertOptions {
  std::string input;
  std::string output;
};
int RunConvert(const ConvertOptions& options);

struct SkinWeightsOptions {
  std::string file;
  std::string method = "heat";  // nearest | blend | heat
  int max_influences = 4;
  std::string output;           // OUT.glb
};
int RunSkinWeights(const SkinWeightsOptions& options);

struct IkOptions {
  std::string file;                 // MODEL.glb (its first skin's skeleton)
  std::string rig;                  // RIG.json (docs/ik-rig.md)
  std::string problems;             // P.csv
  std::string output;               // S.csv
  std::string start = "rest";       // rest | mid-range | previous
  int restarts = 0;
  double budget_us = 0;             // 0: no time budget
  int max_iterations = 1000;
  uint64_t seed = 0;
  std::string solver = "lm";        // lm (IkSolver, Levenberg-Marquardt) | ccd | fabrik
  std::string backend = "builtin";  // with lm: builtin (rigsolve's own LM) | ceres (a ceres::Problem)
  // Frame-to-frame tracking with --start previous (IkSolverOptions of the same names; 0: off).
  double previous_weight = 0;
  double max_joint_step = 0;
  double null_space_avoidance = 0;
};
int RunIk(const IkOptions& options);

// rigsolve fit-pose (docs/fitting.md): skeleton poses from observed OBJ frames or markers.
struct FitPoseOptions {
  std::string file;                 // MODEL.glb (one skin)
  std::vector<std::string> frames;  // 'DIR/*.obj' or files (mesh frames), or with --markers: O.csv observations
  std::string markers;              // M.csv marker set (docs/fitting.md); empty: mesh frames
  std::string method = "lbs";       // lbs | dqs
  double fps = 30;
  int window = 1;
  double smoothness = 0;
  double rest_weight = 0;
  std::string robust = "none";      // none | NAME:S, NAME huber, cauchy, soft_l1, arctan, tukey (metres)
  std::string backend = "builtin";  // builtin | ceres
  std::string rig;                  // optional RIG.json (joint models and limits)
  bool fit_translations = false;    // a local translation per free joint too
  bool fit_scale = false;           // a uniform scale per free joint too
  int max_iterations = 50;
  int threads = 1;
  std::string output;               // OUT.glb
  std::string report;               // R.json, optional
};
int RunFitPose(const FitPoseOptions& options);

// rigsolve fit-weights (docs/fitting.md): skinning weights from a skeleton's animation and OBJ frames.
struct FitWeightsOptions {
  std::string file;                 // MODEL.glb: skeleton + animation whose frame i matches OBJ i at --fps
  std::vector<std::string> frames;  // 'DIR/*.obj' or a list of files
  std::string animation;            // index or name; empty: the first
  std::string method = "lbs";       // lbs | dqs
  double fps = 30;
  int max_influences = 4;
  double smooth = 0;
  std::string backend = "builtin";  // builtin | ceres
  int threads = 1;
  std::string output;               // OUT.glb
  std::string report;               // R.json, optional
  bool error_colors = false;        // write the per-vertex RMSE as COLOR_0 (fit_report.h ErrorColors)
};
int RunFitWeights(const FitWeightsOptions& options);

// rigsolve decompose (docs/fitting.md): bones, weights and a skeleton from a mesh sequence alone.
struct DecomposeOptions {
  std::string rest;                 // REST.obj
  std::vector<std::string> frames;  // 'DIR/*.obj' or a list of files
  int bones = 0;                    // > 0
  bool hierarchy = false;           // infer a joint tree and re-fit with it as a constraint
  std::string method = "lbs";       // lbs | dqs
  std::string backend = "builtin";  // builtin | ceres
  int max_influences = 4;
  int max_iterations = 30;
  double fps = 30;
  uint64_t seed = 0;
  int threads = 1;
  std::string output;               // OUT.glb
  std::string report;               // R.json, optional
  bool error_colors = false;        // write the per-vertex RMSE as COLOR_0 (fit_report.h ErrorColors)
};
int RunDecompose(const DecomposeOptions& options);

struct DemoOptions {
  std::string out_dir = "rigsolve-demo";
};
int RunDemo(const DemoOptions& options);

}  // namespace rigsolve::cli
