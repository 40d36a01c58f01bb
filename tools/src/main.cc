// rigsolve: command-line access to the library. Exit codes: 0 success, 1 bad input (one line naming the
// file and the problem), 2 bad usage.
#include <CLI/CLI.hpp>

#include <cmath>
#include <iostream>
#include <string>

#include "commands.h"

namespace {

// Range checks worded for a person: CLI11's PositiveNumber and NonNegativeNumber name the type's
// limits as the range (a 309-digit number for a double).
double ParseForCheck(const std::string& text, bool* ok) {
  try {
    size_t used = 0;
    const double v = std::stod(text, &used);
    *ok = used == text.size() && std::isfinite(v);
    return v;
  } catch (const std::exception&) {
    *ok = false;
    return 0;
  }
}

// Numbers greater than 0 (`strict`) or at least 0.
CLI::Validator AtLeastZero(bool strict) {
  return CLI::Validator(
      [strict](std::string& text) -> std::string {
        bool ok = false;
        const double v = ParseForCheck(text, &ok);
        if (!ok) return "'" + text + "' is not a number";
        if (strict ? v > 0 : v >= 0) return "";
        return std::string(strict ? "must be greater than 0" : "must be 0 or more") + ", got " + text;
      },
      strict ? "> 0" : ">= 0", strict ? "Positive" : "NonNegative");
}
CLI::Validator Positive() { return AtLeastZero(true); }
CLI::Validator NonNegative() { return AtLeastZero(false); }

// A value that used to be accepted and no longer is: a usage error whose message says what to write
// instead (placed before IsMember, whose "not in {...}" would not). No description, so --help shows
// only the current choices.
CLI::Validator Retired(const std::string& value, const std::string& message) {
  return CLI::Validator([value, message](std::string& text) { return text == value ? message : std::string(); }, "");
}

// A flag that used to exist: hidden from --help; giving it is a usage error, `message` (one line).
void AddRetiredFlag(CLI::App* app, const std::string& name, const std::string& message) {
  app->add_flag_callback(name, [message] { throw CLI::ValidationError(message); })->group("");
}

}  // namespace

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
  CLI::App* convert_cmd = app.add_subcommand("convert", "Write a glTF file as one .glb (buffers and images embedded), every part kept");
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
  ik_cmd->add_option("--restarts", ik.restarts, "Seeded random restarts (lm solver)")->check(NonNegative())->capture_default_str();
  ik_cmd->add_option("--budget-us", ik.budget_us, "Wall-clock budget per problem in microseconds (0: none)")
      ->check(NonNegative())->capture_default_str();
  ik_cmd->add_option("--max-iterations", ik.max_iterations, "Iteration budget per problem")->check(Positive())->capture_default_str();
  ik_cmd->add_option("--seed", ik.seed, "Seed of the random restarts")->capture_default_str();
  ik_cmd->add_option("--solver", ik.solver, "lm: IkSolver, bounded Levenberg-Marquardt (its backend: --backend); ccd, fabrik: baselines")
      ->check(Retired("ceres", "'ceres' is gone: it ran rigsolve's built-in solver; use --solver lm --backend builtin (the same) "
                               "or --solver lm --backend ceres (Ceres)"))
      ->check(CLI::IsMember({"lm", "ccd", "fabrik"}))->capture_default_str();
  ik_cmd->add_option("--backend", ik.backend,
                     "With --solver lm: builtin (rigsolve's projected Levenberg-Marquardt, no allocation per solve) or ceres "
                     "(the same problem through a reused ceres::Problem)")
      ->check(CLI::IsMember({"builtin", "ceres"}))->capture_default_str();
  AddRetiredFlag(ik_cmd, "--ceres-problem", "--ceres-problem is gone: use --backend ceres (the same ceres::Problem backend)");
  ik_cmd->add_option("--previous-weight", ik.previous_weight,
                     "With --start previous: pull towards the previous answer (1e-4 for tracking; docs/ik-rig.md)")
      ->check(NonNegative())->capture_default_str();
  ik_cmd->add_option("--max-joint-step", ik.max_joint_step,
                     "With --start previous: no rotation parameter moves more than this many radians a problem (0: off)")
      ->check(NonNegative())->capture_default_str();
  ik_cmd->add_option("--null-space-avoidance", ik.null_space_avoidance,
                     "With --start previous and --previous-weight: null-space steps away from the joint limits (gain; 0: off)")
      ->check(NonNegative())->capture_default_str();

  FitPoseOptions fit_pose;
  CLI::App* fit_pose_cmd = app.add_subcommand("fit-pose", "Fit skeleton poses to observed OBJ frames or markers (docs/fitting.md)");
  fit_pose_cmd->add_option("file", fit_pose.file, ".gltf or .glb file with one skin")->required();
  fit_pose_cmd->add_option("--frames", fit_pose.frames,
                           "Frames in the model's vertex order: 'DIR/*.obj' or a list of files; with --markers: O.csv observations")
      ->required()->expected(1, -1);
  fit_pose_cmd->add_option("--markers", fit_pose.markers, "M.csv marker set: name,attach,target,x,y,z");
  fit_pose_cmd->add_option("--method", fit_pose.method, "Skinning method")->check(CLI::IsMember({"lbs", "dqs"}))->capture_default_str();
  fit_pose_cmd->add_option("--fps", fit_pose.fps, "Frame i is written at time i / fps")->check(Positive())->capture_default_str();
  fit_pose_cmd->add_option("--window", fit_pose.window, "Frames solved jointly")->check(Positive())->capture_default_str();
  fit_pose_cmd->add_option("--smoothness", fit_pose.smoothness, "Weight pulling neighbouring frames' parameters together")
      ->check(NonNegative())->capture_default_str();
  fit_pose_cmd->add_option("--rest-weight", fit_pose.rest_weight, "Weight pulling parameters towards the rest pose")
      ->check(NonNegative())->capture_default_str();
  fit_pose_cmd->add_option("--robust", fit_pose.robust,
                           "none, or NAME:SCALE with NAME huber, cauchy, soft_l1, arctan or tukey (SCALE in metres)")
      ->capture_default_str();
  fit_pose_cmd->add_option("--backend", fit_pose.backend,
                           "builtin: rigsolve's Levenberg-Marquardt (faster, measured); ceres: a ceres::Problem over the same residuals")
      ->check(CLI::IsMember({"builtin", "ceres"}))->capture_default_str();
  fit_pose_cmd->add_option("--rig", fit_pose.rig, "IK rig description RIG.json: joint models and limits (docs/ik-rig.md)");
  fit_pose_cmd->add_flag("--fit-translations", fit_pose.fit_translations, "Also fit each free joint's local translation");
  fit_pose_cmd->add_flag("--fit-scale", fit_pose.fit_scale, "Also fit each free joint's uniform scale");
  fit_pose_cmd->add_option("--max-iterations", fit_pose.max_iterations, "Iterations per window")->check(Positive())->capture_default_str();
  fit_pose_cmd->add_option("--threads", fit_pose.threads, "Threads")->check(Positive())->capture_default_str();
  fit_pose_cmd->add_option("-o,--output", fit_pose.output, "OUT.glb: the model with the fitted animation")->required();
  fit_pose_cmd->add_option("--report", fit_pose.report, "R.json: per-frame errors, status, iterations, time");

  // fit-weights and decompose: the error map (fit_report.h ErrorColors).
  constexpr const char* kErrorColorsHelp =
      "Write each vertex's RMSE over the frames as COLOR_0: blue at 0, cyan, green, yellow, red at the worst vertex "
      "(linear ramp in four equal steps)";
  FitWeightsOptions fit_weights;
  CLI::App* fit_weights_cmd = app.add_subcommand("fit-weights", "Fit skinning weights to observed OBJ frames of an animated model (docs/fitting.md)");
  fit_weights_cmd->add_option("file", fit_weights.file, ".gltf or .glb file with one skin and an animation")->required();
  fit_weights_cmd->add_option("--frames", fit_weights.frames, "'DIR/*.obj' or a list of files; frame i matches the animation at i / fps")
      ->required()->expected(1, -1);
  fit_weights_cmd->add_option("--animation", fit_weights.animation, "Animation index or name (default: the first)");
  fit_weights_cmd->add_option("--method", fit_weights.method, "Skinning method")->check(CLI::IsMember({"lbs", "dqs"}))->capture_default_str();
  fit_weights_cmd->add_option("--fps", fit_weights.fps, "Frames per second of the OBJ sequence")->check(Positive())->capture_default_str();
  fit_weights_cmd->add_option("--max-influences", fit_weights.max_influences, "Influences per vertex")->check(CLI::Range(1, 8))->capture_default_str();
  fit_weights_cmd->add_option("--smooth", fit_weights.smooth, "Laplacian smoothness weight")->check(NonNegative())->capture_default_str();
  fit_weights_cmd->add_option("--backend", fit_weights.backend,
                              "builtin: rigsolve's active-set / Levenberg-Marquardt solvers (faster); ceres: a ceres::Problem "
                              "per vertex on the simplex manifold")
      ->check(CLI::IsMember({"builtin", "ceres"}))->capture_default_str();
  fit_weights_cmd->add_option("--threads", fit_weights.threads, "Threads")->check(Positive())->capture_default_str();
  fit_weights_cmd->add_option("-o,--output", fit_weights.output, "OUT.glb: the model with the fitted weights")->required();
  fit_weights_cmd->add_option("--report", fit_weights.report, "R.json: per-sweep RMSE, per-vertex error, the file's weights compared, timings");
  fit_weights_cmd->add_flag("--error-colors", fit_weights.error_colors, kErrorColorsHelp);

  DecomposeOptions decompose;
  CLI::App* decompose_cmd = app.add_subcommand("decompose", "Decompose a mesh sequence into bones, weights and (with --hierarchy) a skeleton");
  decompose_cmd->add_option("--rest", decompose.rest, "REST.obj")->required();
  decompose_cmd->add_option("--frames", decompose.frames, "'DIR/*.obj' or a list of files, in REST.obj's vertex order")
      ->required()->expected(1, -1);
  decompose_cmd->add_option("--bones", decompose.bones, "Number of bones")->required()->check(Positive());
  decompose_cmd->add_flag("--hierarchy", decompose.hierarchy, "Infer a joint hierarchy and re-fit with it as a constraint");
  decompose_cmd->add_option("--method", decompose.method, "Skinning method")->check(CLI::IsMember({"lbs", "dqs"}))->capture_default_str();
  decompose_cmd->add_option("--backend", decompose.backend,
                            "builtin: rigsolve's solvers (faster, measured); ceres: every weight, transform and pose fit on Ceres")
      ->check(CLI::IsMember({"builtin", "ceres"}))->capture_default_str();
  decompose_cmd->add_option("--max-influences", decompose.max_influences, "Influences per vertex")->check(CLI::Range(1, 8))->capture_default_str();
  decompose_cmd->add_option("--max-iterations", decompose.max_iterations, "Alternations of the weight and transform fits")
      ->check(Positive())->capture_default_str();
  decompose_cmd->add_option("--fps", decompose.fps, "Frame i is written at time i / fps")->check(Positive())->capture_default_str();
  decompose_cmd->add_option("--seed", decompose.seed, "Seed of the initial clustering")->capture_default_str();
  decompose_cmd->add_option("--threads", decompose.threads, "Threads")->check(Positive())->capture_default_str();
  decompose_cmd->add_option("-o,--output", decompose.output, "OUT.glb: skeleton, weights and animation")->required();
  decompose_cmd->add_option("--report", decompose.report, "R.json: per-iteration RMSE, per-vertex error, joint drift, timings");
  decompose_cmd->add_flag("--error-colors", decompose.error_colors, kErrorColorsHelp);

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
  if (*fit_pose_cmd) return RunFitPose(fit_pose);
  if (*fit_weights_cmd) return RunFitWeights(fit_weights);
  if (*decompose_cmd) return RunDecompose(decompose);
  if (*demo_cmd) return RunDemo(demo);
  return 2;
}
