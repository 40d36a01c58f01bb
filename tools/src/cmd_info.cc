// rigsolve info FILE [--json]: what a glTF file holds, as rigsolve reads it, and its spec violations.
#include <nlohmann/json.hpp>

#include <algorithm>
#include <iostream>

#include "cli_util.h"
#include "commands.h"
#include "rigsolve/io/gltf.h"

namespace rigsolve::cli {
namespace {

// Most influences with non-zero weight on any one vertex.
int MaxInfluences(const SkinWeights& w) {
  int best = 0;
  for (int v = 0; v < w.num_vertices(); ++v) {
    int n = 0;
    for (int i = 0; i < w.influences; ++i) n += w.weight(v, i) > 0;
    best = std::max(best, n);
  }
  return best;
}

nlohmann::json Describe(const GltfDocument& doc) {
  nlohmann::json j;
  j["skins"] = nlohmann::json::array();
  for (const Skin& skin : doc.skins) {
    nlohmann::json joints = nlohmann::json::array();
    const Skeleton& s = skin.skeleton;
    for (int i = 0; i < s.num_joints(); ++i) {
      joints.push_back({{"name", s.name(i)}, {"parent", s.parent(i) == kNoParent ? nlohmann::json(nullptr) : nlohmann::json(s.name(s.parent(i)))},
                        {"node", s.source_index(i)},
                        {"skin_joint", std::find(skin.joint_of_slot.begin(), skin.joint_of_slot.end(), i) != skin.joint_of_slot.end()}});
    }
    j["skins"].push_back({{"name", skin.name}, {"joints", joints}, {"skin_joints", skin.joint_of_slot.size()}});
  }
  j["meshes"] = nlohmann::json::array();
  for (const Mesh& mesh : doc.meshes) {
    nlohmann::json prims = nlohmann::json::array();
    for (const MeshPrimitive& p : mesh.primitives) {
      const WeightSumStats st = p.weights.SumStats(1e-3);
      prims.push_back({{"vertices", p.positions.rows()},
                       {"triangles", p.indices.empty() ? p.positions.rows() / 3 : static_cast<Eigen::Index>(p.indices.size() / 3)},
                       {"normals", p.normals.rows() > 0},
                       {"influence_sets", p.influence_sets},
                       {"max_influences", MaxInfluences(p.weights)},
                       {"weight_sum", {{"min", st.min_sum}, {"max", st.max_sum}, {"unnormalized", st.num_unnormalized}, {"zero", st.num_zero}}}});
    }
    j["meshes"].push_back({{"name", mesh.name}, {"skin", mesh.skin}, {"primitives", prims},
                           {"morph_weights", mesh.morph_weights}, {"morph_target_names", mesh.morph_target_names}});
  }
  j["static_meshes"] = doc.num_static_meshes;
  j["animations"] = nlohmann::json::array();
  for (const Animation& a : doc.animations) {
    j["animations"].push_back({{"name", a.name}, {"start", a.StartTime()}, {"end", a.EndTime()},
                               {"duration", a.EndTime()}, {"channels", a.channels.size()},
                               {"morph_weight_channels", a.morph_channels.size()}});
  }
  j["diagnostics"] = nlohmann::json::array();
  for (const Diagnostic& d : doc.diagnostics) j["diagnostics"].push_back({{"code", d.code}, {"message", d.message}});
  return j;
}

void PrintText(const std::string& file, const nlohmann::json& j) {
  std::cout << file << "\n";
  for (const auto& skin : j["skins"]) {
    std::cout << "skin '" << skin["name"].get<std::string>() << "': " << skin["joints"].size() << " joints ("
              << skin["skin_joints"] << " skinned)\n";
    for (const auto& joint : skin["joints"]) {
      std::cout << "  " << joint["name"].get<std::string>() << "  parent: "
                << (joint["parent"].is_null() ? "-" : joint["parent"].get<std::string>()) << "\n";
    }
  }
  for (const auto& mesh : j["meshes"]) {
    std::cout << "mesh '" << mesh["name"].get<std::string>() << "' (skin " << mesh["skin"] << ")\n";
    if (!mesh["morph_weights"].empty()) {
      std::cout << "  " << mesh["morph_weights"].size() << " morph target(s), default weights " << mesh["morph_weights"].dump();
      if (!mesh["morph_target_names"].empty()) std::cout << ", names " << mesh["morph_target_names"].dump();
      std::cout << "\n";
    }
    for (const auto& p : mesh["primitives"]) {
      const auto& ws = p["weight_sum"];
      std::cout << "  " << p["vertices"] << " vertices, " << p["triangles"] << " triangles, " << p["influence_sets"]
                << " influence set(s), max " << p["max_influences"] << " influences, weight sums " << ws["min"].get<double>()
                << ".." << ws["max"].get<double>() << " (" << ws["unnormalized"] << " not summing to one)\n";
    }
  }
  if (j["static_meshes"].get<int>() > 0) std::cout << j["static_meshes"] << " unskinned mesh node(s), not read\n";
  for (const auto& a : j["animations"]) {
    std::cout << "animation '" << a["name"].get<std::string>() << "': " << a["duration"].get<double>() << " s (keys "
              << a["start"].get<double>() << ".." << a["end"].get<double>() << "), " << a["channels"] << " channels"
              << (a["morph_weight_channels"].get<size_t>() > 0 ? ", " + std::to_string(a["morph_weight_channels"].get<size_t>()) + " morph weight channel(s)" : std::string()) << "\n";
  }
  std::cout << j["diagnostics"].size() << " spec violation(s) or skipped feature(s)\n";
  for (const auto& d : j["diagnostics"]) {
    std::cout << "  " << d["code"].get<std::string>() << ": " << d["message"].get<std::string>() << "\n";
  }
}

}  // namespace

int RunInfo(const InfoOptions& options) {
  Result<GltfDocument> doc = ReadGltf(options.file);
  if (!doc.ok()) return Fail(doc.status().message());
  const nlohmann::json j = Describe(*doc);
  if (options.json) std::cout << j.dump(2) << "\n";
  else PrintText(options.file, j);
  return 0;
}

}  // namespace rigsolve::cli
