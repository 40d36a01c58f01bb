// rigsolve: command-line access to the library. Exit codes: 0 success, 1 bad input (one line naming the
// file and the problem), 2 bad usage.
#include <CLI/CLI.hpp>

#include <iostream>

#include "commands.h"

int main(int argc, char** argv) {
  using namespace rigsolve::cli;
  CLI::App app{"rigsolve: skinning, inverse kinematics and fitting for skeletal characters"};
  app.require_subcommand(1);

  InfoOptions info;
  CLI::App* info_cmd = app.add_subcommand("info", "List skins, joints, meshes, animations and spec violations");
  info_cmd->add_option("file", info.file, ".gltf or .glb file")->required();
  info_cmd->add_flag("--json", info.json, "Print JSON instead of text");

  PoseOptions pose;
  CLI::App* pose_cmd = app.add_subcommand("pose", "Evaluate an animation and write the skinned mesh");
  pose_cmd->add_option("file", pose.file, ".gltf or .glb file")->required();
  pose_cmd->add_option("--animation", pose.animation, "Animation index or name (default: the first)");
  auto* time_opt = pose_cmd->add_option("--time", pose.time, "Time in seconds (default: the rest pose)");
  pose_cmd->add_option("--times", pose.times, "Range A:B:STEP in seconds, B included; writes OUT_%04d")->excludes(time_opt);
  pose_cmd->add_option("--method", pose.method, "Skinning method")->check(CLI::IsMember({"lbs"}));
  pose_cmd->add_option("-o,--output", pose.output, "OUT.obj or OUT.glb (world space)")->required();

  ConvertOptions convert;
  CLI::App* convert_cmd = app.add_subcommand("convert", "Read a glTF file and write it back as .glb through rigsolve's types");
  convert_cmd->add_option("input", convert.input, ".gltf or .glb file")->required();
  convert_cmd->add_option("output", convert.output, "OUT.glb")->required();

  DemoOptions demo;
  CLI::App* demo_cmd = app.add_subcommand("demo", "Generate a skinned character, pose it and write .glb files");
  demo_cmd->add_option("-o,--out-dir", demo.out_dir, "Folder for the output files")->capture_default_str();

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    app.exit(e);
    return 2;
  }
  if (*info_cmd) return RunInfo(info);
  if (*pose_cmd) return RunPose(pose);
  if (*convert_cmd) return RunConvert(convert);
  if (*demo_cmd) return RunDemo(demo);
  return 2;
}
