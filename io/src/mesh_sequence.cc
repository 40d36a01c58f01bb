#include "rigsolve/io/mesh_sequence.h"

#include <fnmatch.h>

#include <algorithm>
#include <filesystem>
#include <limits>
#include <system_error>

namespace rigsolve {
namespace {

bool IsDigit(char c) { return c >= '0' && c <= '9'; }
bool HasWildcard(std::string_view s) { return s.find_first_of("*?[") != std::string_view::npos; }

}  // namespace

bool NaturalLess(std::string_view a, std::string_view b) {
  int zeros = 0;  // first digit run whose leading zeros differ: < 0 when a has fewer
  size_t i = 0, j = 0;
  while (i < a.size() && j < b.size()) {
    if (IsDigit(a[i]) && IsDigit(b[j])) {
      size_t ie = i, je = j;
      while (ie < a.size() && IsDigit(a[ie])) ++ie;
      while (je < b.size() && IsDigit(b[je])) ++je;
      // Leading zeros do not change the value (keep one digit of an all-zero run).
      const size_t i0 = i, j0 = j;
      while (i + 1 < ie && a[i] == '0') ++i;
      while (j + 1 < je && b[j] == '0') ++j;
      if (ie - i != je - j) return ie - i < je - j;
      const int c = a.substr(i, ie - i).compare(b.substr(j, je - j));
      if (c != 0) return c < 0;
      if (zeros == 0 && i - i0 != j - j0) zeros = i - i0 < j - j0 ? -1 : 1;
      i = ie;
      j = je;
    } else {
      if (a[i] != b[j]) return static_cast<unsigned char>(a[i]) < static_cast<unsigned char>(b[j]);
      ++i;
      ++j;
    }
  }
  if (i < a.size() || j < b.size()) return i == a.size();  // a proper prefix comes first
  return zeros < 0;
}

Result<std::vector<std::string>> ExpandFramePattern(const std::string& pattern) {
  namespace fs = std::filesystem;
  if (pattern.empty()) return InvalidArgument("the frame pattern is empty");
  const size_t slash = pattern.rfind('/');
  const std::string dir = slash == std::string::npos ? "" : pattern.substr(0, slash + 1);  // with its '/'
  const std::string name = pattern.substr(dir.size());
  if (name.empty()) return InvalidArgument("frame pattern '" + pattern + "' names a folder, not files");
  const std::string hint = HasWildcard(dir) ? " (wildcards are matched in the file name only)" : "";
  std::error_code ec;
  if (!HasWildcard(name)) {
    const fs::file_status st = fs::status(pattern, ec);
    if (!fs::exists(st)) return NotFound("no file matches '" + pattern + "'" + hint);
    if (!fs::is_regular_file(st)) return NotFound("frame pattern '" + pattern + "' names something that is not a file");
    return std::vector<std::string>{pattern};
  }
  const fs::path folder = dir.empty() ? fs::path(".") : fs::path(dir);
  if (!fs::is_directory(folder, ec)) return NotFound("frame pattern '" + pattern + "': no folder '" + folder.string() + "'" + hint);
  std::vector<std::string> names;
  fs::directory_iterator it(folder, ec), end;
  for (; !ec && it != end; it.increment(ec)) {
    const std::string file = it->path().filename().string();
    if (fnmatch(name.c_str(), file.c_str(), FNM_PERIOD) != 0) continue;
    std::error_code type_ec;
    if (fs::is_regular_file(it->path(), type_ec)) names.push_back(file);  // follows links
  }
  if (ec) return IoError("frame pattern '" + pattern + "': cannot list '" + folder.string() + "': " + ec.message());
  if (names.empty()) return NotFound("no file matches '" + pattern + "'");
  std::sort(names.begin(), names.end(), [](const std::string& a, const std::string& b) { return NaturalLess(a, b); });
  for (std::string& n : names) n = dir + n;
  return names;
}

Result<std::vector<std::string>> ExpandFrameList(const std::vector<std::string>& items) {
  if (items.empty()) return InvalidArgument("no frames given");
  if (items.size() == 1) return ExpandFramePattern(items[0]);
  std::vector<std::string> files;
  for (const std::string& item : items) {
    Result<std::vector<std::string>> matched = ExpandFramePattern(item);
    if (!matched.ok()) return matched.status();
    files.insert(files.end(), matched->begin(), matched->end());
  }
  std::sort(files.begin(), files.end(), [](const std::string& a, const std::string& b) { return NaturalLess(a, b); });
  const auto twice = std::adjacent_find(files.begin(), files.end());
  if (twice != files.end()) return InvalidArgument(*twice + ": given twice as a frame");
  return files;
}

Result<MeshSequence> ReadMeshSequence(const std::string& pattern, int expected_vertices, const ObjReadOptions& options) {
  return ReadMeshSequence(std::vector<std::string>{pattern}, expected_vertices, options);
}

Result<MeshSequence> ReadMeshSequence(const std::vector<std::string>& frames, int expected_vertices,
                                      const ObjReadOptions& options) {
  Result<std::vector<std::string>> files = ExpandFrameList(frames);
  if (!files.ok()) return files.status();
  MeshSequence seq;
  seq.files = std::move(files).value();
  seq.frames.reserve(seq.files.size());
  for (size_t f = 0; f < seq.files.size(); ++f) {
    Result<ObjMesh> mesh = ReadObj(seq.files[f], options);
    if (!mesh.ok()) return mesh.status();
    const Eigen::Index n = mesh->positions.rows();
    if (expected_vertices >= 0 && n != expected_vertices) {
      return InvalidArgument(seq.files[f] + ": " + std::to_string(n) + " vertices, but the model has " +
                             std::to_string(expected_vertices));
    }
    if (f > 0 && n != seq.frames[0].rows()) {
      return InvalidArgument(seq.files[f] + ": " + std::to_string(n) + " vertices, but the first frame " + seq.files[0] +
                             " has " + std::to_string(seq.frames[0].rows()));
    }
    if (f == 0) seq.indices = std::move(mesh->indices);
    seq.frames.push_back(std::move(mesh->positions));
  }
  return seq;
}

std::vector<uint32_t> TriangleCorners(const MeshPrimitive& primitive) {
  if (!primitive.indices.empty()) return primitive.indices;
  std::vector<uint32_t> corners(static_cast<size_t>(primitive.positions.rows()) / 3 * 3);
  for (size_t i = 0; i < corners.size(); ++i) corners[i] = static_cast<uint32_t>(i);
  return corners;
}

namespace {

// The targets of every mesh with parts in `set`, spread over the gathered rows (see SkinnedMeshSet).
void GatherMorphTargets(const GltfDocument& doc, SkinnedMeshSet* set) {
  const Eigen::Index total = set->rest.rows();
  for (size_t first = 0; first < set->parts.size();) {
    const int m = set->parts[first].mesh;
    size_t end = first;
    while (end < set->parts.size() && set->parts[end].mesh == m) ++end;
    const Mesh& mesh = doc.meshes[m];
    // A mesh built in memory may leave its weights empty: zeros, as the writer takes them.
    size_t count = mesh.morph_weights.size();
    for (size_t i = first; i < end; ++i) count = std::max(count, mesh.primitives[set->parts[i].primitive].morph_targets.size());
    for (size_t t = 0; t < count; ++t) {
      MorphTarget gathered;
      bool normals = false;
      for (size_t i = first; i < end; ++i) {
        const std::vector<MorphTarget>& targets = mesh.primitives[set->parts[i].primitive].morph_targets;
        normals |= t < targets.size() && targets[t].normals.rows() != 0;
      }
      gathered.positions = Points3d::Zero(total, 3);
      if (normals) gathered.normals = Points3d::Zero(total, 3);
      for (size_t i = first; i < end; ++i) {
        const SkinnedMeshSet::Part& part = set->parts[i];
        const std::vector<MorphTarget>& targets = mesh.primitives[part.primitive].morph_targets;
        if (t >= targets.size()) continue;
        if (targets[t].positions.rows() == part.num_vertices) {
          gathered.positions.middleRows(part.first_vertex, part.num_vertices) = targets[t].positions;
        }
        if (normals && targets[t].normals.rows() == part.num_vertices) {
          gathered.normals.middleRows(part.first_vertex, part.num_vertices) = targets[t].normals;
        }
      }
      set->morph_targets.push_back(std::move(gathered));
      set->morph_weights.push_back(t < mesh.morph_weights.size() ? mesh.morph_weights[t] : 0.0);
    }
    first = end;
  }
}

}  // namespace

Result<SkinnedMeshSet> GatherSkinnedMeshes(const GltfDocument& doc, int skin) {
  const int num_skins = static_cast<int>(doc.skins.size());
  if (skin < 0 || skin >= num_skins) {
    return OutOfRange("skin " + std::to_string(skin) + " is out of range (the document has " + std::to_string(num_skins) +
                      " skins)");
  }
  constexpr int64_t kMaxVertices = std::numeric_limits<int>::max();
  SkinnedMeshSet set;
  int64_t total = 0, document_total = 0;
  int influences = 0;
  for (size_t m = 0; m < doc.meshes.size(); ++m) {
    const Mesh& mesh = doc.meshes[m];
    for (size_t p = 0; p < mesh.primitives.size(); ++p) {
      const MeshPrimitive& prim = mesh.primitives[p];
      const int64_t v = prim.positions.rows();
      const int64_t document_first = document_total;
      document_total += v;
      if (mesh.skin != skin) continue;
      const std::string label = "mesh " + std::to_string(m) + " ('" + mesh.name + "') primitive " + std::to_string(p);
      if (v == 0) return InvalidArgument(label + ": has no vertices");
      if (prim.weights.influences <= 0) return InvalidArgument(label + ": is bound to skin " + std::to_string(skin) + " but has no weights");
      if (prim.weights.num_vertices() != v || prim.weights.joints.size() != prim.weights.weights.size()) {
        return InvalidArgument(label + ": weights for " + std::to_string(prim.weights.num_vertices()) + " vertices, but " +
                               std::to_string(v) + " positions");
      }
      if (prim.indices.empty() && v % 3 != 0) {
        return InvalidArgument(label + ": non-indexed triangles need a multiple of 3 vertices, not " + std::to_string(v));
      }
      if (prim.indices.size() % 3 != 0) {
        return InvalidArgument(label + ": " + std::to_string(prim.indices.size()) + " indices is not a multiple of 3");
      }
      for (uint32_t i : prim.indices) {
        if (i >= v) return OutOfRange(label + ": index " + std::to_string(i) + " is past the " + std::to_string(v) + " vertices");
      }
      if (total + v > kMaxVertices || document_total > kMaxVertices) {
        return InvalidArgument("skin " + std::to_string(skin) + ": more than 2^31 - 1 vertices");
      }
      set.parts.push_back({static_cast<int>(m), static_cast<int>(p), static_cast<int>(total), static_cast<int>(v),
                           static_cast<int>(document_first)});
      total += v;
      influences = std::max(influences, prim.weights.influences);
    }
  }
  if (document_total > kMaxVertices) return InvalidArgument("the document has more than 2^31 - 1 vertices");
  if (set.parts.empty()) {
    return NotFound("no mesh is bound to skin " + std::to_string(skin) + " ('" + doc.skins[skin].name + "')");
  }
  set.document_vertices = static_cast<int>(document_total);
  set.rest.resize(total, 3);
  set.weights = SkinWeights::Zeros(static_cast<int>(total), influences);
  for (const SkinnedMeshSet::Part& part : set.parts) {
    const MeshPrimitive& prim = doc.meshes[part.mesh].primitives[part.primitive];
    set.rest.middleRows(part.first_vertex, part.num_vertices) = prim.positions;
    const int k = prim.weights.influences;
    for (int v = 0; v < part.num_vertices; ++v) {
      for (int i = 0; i < k; ++i) {
        set.weights.joint(part.first_vertex + v, i) = prim.weights.joint(v, i);
        set.weights.weight(part.first_vertex + v, i) = prim.weights.weight(v, i);
      }
    }
    for (uint32_t i : TriangleCorners(prim)) set.indices.push_back(static_cast<uint32_t>(part.first_vertex) + i);
  }
  GatherMorphTargets(doc, &set);
  return set;
}

Points3d MorphedRest(const SkinnedMeshSet& set) {
  Points3d out;
  if (!ApplyMorphTargets(set.rest, set.morph_targets, set.morph_weights, MorphAttribute::kPositions, &out).ok()) return set.rest;
  return out;
}

}  // namespace rigsolve
