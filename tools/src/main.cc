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
  pose_cmd->add_option("--method", pose.method, "Skinning method")->check(CLI::IsMember({"lbs", "dqs", "cor", "blend"}))->capture_default_str();
  pose_cmd->add_option("-o,--output", pose.output, "OUT.obj or OUT.glb (world space)")->required();
  pose_cmd->add_flag("--volume", pose.volume, "Print each closed primitive's volume change (posed / rest)");

  ConvertOptions convert;
  CLI::App* convert_cmd = app.add_subcommand("convert", "Read a glTF file and write it back as .glb through rigsolve's types");
  convert_cmd->add_option("input", convert.input, ".gltf or .glb file")->required();
  convert_cmd->add_option("output", convert.output, "OUT.glb")->required();

  SkinWeightsOptions skin_weights;
  CLI::App* skin_weights_cmd = app.add_subcommand("skin-weights", "Re-skin a rigged model's meshes from its skeleton");
  skin_weights_cmd->add_option("file", skin_weights.file, ".gltf or .glb file with a skin")->required();
  skin_weights_cmd->add_option("--method", skin_weights.method, "Weight initialisation")
      ->check(CLI::IsMember({"nearest", "blend", "heat"}))->capture_default_str();
  skin_weights_cmd->add_option("--max-influences", skin_weights.max_influences, "Influences kept per vertex")
      ->check(CLI::Range(1, 8))->capture_default_str();
  skin_weights_cmd->add_option("-o,--output", skin_weights.output, "OUT.glb")->required();

  IkOptions ik;
  CLI::App* ik_cmd = app.add_subcommand("ik", "Solve inverse-kinematics problems from a CSV file (docs/ik-rig.md)");
  ik_cmd->add_option("file", ik.file, ".gltf or .glb file with a skin")->required();
  ik_cmd->add_option("--rig", ik.rig, "IK rig description, RIG.json")->required();
  ik_cmd->add_option("--problems", ik.problems, "P.csv: id,effector,px,py,pz,qx,qy,qz,qw,weight")->required();
  ik_cmd->add_option("-o,--output", ik.output, "S.csv: one row per problem with its status, errors and local joint transforms")->required();
  ik_cmd->add_option("--start", ik.start, "Start pose of each problem")
      ->check(CLI::IsMember({"rest", "mid-range", "previous"}))->capture_default_str();
  ik_cmd->add_option("--restarts", ik.restarts, "Seeded random restarts (ceres solver)")->check(CLI::NonNegativeNumber)->capture_default_str();
  ik_cmd->add_option("--budget-us", ik.budget_us, "Wall-clock budget per problem in microseconds (0: none)")
      ->check(CLI::NonNegativeNumber)->capture_default_str();
  ik_cmd->add_option("--max-iterations", ik.max_iterations, "Iteration budget per problem")->check(CLI::PositiveNumber)->capture_default_str();
  ik_cmd->add_option("--seed", ik.seed, "Seed of the random restarts")->capture_default_str();
  ik_cmd->add_option("--solver", ik.solver, "ceres: rigsolve's bounded Levenberg-Marquardt; ccd, fabrik: baselines")
      ->check(CLI::IsMember({"ceres", "ccd", "fabrik"}))->capture_default_str();
  ik_cmd->add_flag("--ceres-problem", ik.ceres_problem, "Solve through a ceres::Problem (reference backend) instead of the built-in solver");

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
  if (*skin_weights_cmd) return RunSkinWeights(skin_weights);
  if (*ik_cmd) return RunIk(ik);
  if (*demo_cmd) return RunDemo(demo);
  return 2;
}
