// The rigsolve command's subcommands: each has an options struct filled by main.cc's CLI11 parser and
// a Run function returning the process exit code (0 success, 1 bad input; usage errors never get here).
#pragma once

#include <cstdint>
#include <string>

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
  std::string solver = "ceres";     // ceres | ccd | fabrik
  bool ceres_problem = false;       // the ceres::Problem backend instead of the built-in LM
};
int RunIk(const IkOptions& options);

struct DemoOptions {
  std::string out_dir = "rigsolve-demo";
};
int RunDemo(const DemoOptions& options);

}  // namespace rigsolve::cli
