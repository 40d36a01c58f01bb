// The rigsolve command's subcommands: each has an options struct filled by main.cc's CLI11 parser and
// a Run function returning the process exit code (0 success, 1 bad input; usage errors never get here).
#pragma once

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
};
int RunPose(const PoseOptions& options);

struct ConvertOptions {
  std::string input;
  std::string output;
};
int RunConvert(const ConvertOptions& options);

struct DemoOptions {
  std::string out_dir = "rigsolve-demo";
};
int RunDemo(const DemoOptions& options);

}  // namespace rigsolve::cli
