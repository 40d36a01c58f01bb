// io/: the glTF document (skins, meshes, animations), reading .gltf / .glb, writing .glb, the
// generated sample character, OBJ files, mesh sequences and a skin's meshes gathered for fitting.
#include <pybind11/stl.h>

#include <climits>
#include <optional>

#include "common.h"
#include "rigsolve/io/gltf.h"
#include "rigsolve/io/mesh_sequence.h"
#include "rigsolve/io/obj.h"
#include "rigsolve/io/sample_character.h"
#include "types.h"

namespace rigsolve::python {

// ---- Canonical arrays -------------------------------------------------------------------------------

py::object CanonPositions(const py::object& obj) {
  if (obj.is_none()) throw py::type_error("positions: a primitive needs (V, 3) positions, got None");
  return Float64Array(obj, "positions", {-1, 3}, "(V, 3)");
}

py::object CanonNormals(const py::object& obj) {
  if (obj.is_none()) return py::none();
  return Float64Array(obj, "normals", {-1, 3}, "(V, 3)");
}

py::object CanonFaces(const py::object& obj) {
  if (obj.is_none()) return py::none();
  py::array a = AsArray(obj, "faces");
  RequireInteger(a, "faces");
  CheckShape(a, "faces", {-1, 3}, "(F, 3)");
  py::array_t<int64_t, py::array::c_style> wide =
      py::array_t<int64_t, py::array::c_style | py::array::forcecast>::ensure(a);
  for (py::ssize_t i = 0; i < wide.size(); ++i) {
    const int64_t x = wide.data()[i];
    if (x < 0 || x > INT_MAX) {
      throw py::value_error("faces[" + std::to_string(i / 3) + ", " + std::to_string(i % 3) +
                            "] = " + std::to_string(x) + " is not a vertex index");
    }
  }
  return py::array_t<int32_t, py::array::c_style | py::array::forcecast>::ensure(a);
}

py::object CanonJointIndices(const py::object& obj) {
  if (obj.is_none()) return py::none();
  py::array a = AsArray(obj, "joint_indices");
  RequireInteger(a, "joint_indices");
  CheckShape(a, "joint_indices", {-1, -1}, "(V, k)");
  py::array_t<int64_t, py::array::c_style> wide =
      py::array_t<int64_t, py::array::c_style | py::array::forcecast>::ensure(a);
  for (py::ssize_t i = 0; i < wide.size(); ++i) {
    const int64_t x = wide.data()[i];
    if (x < 0 || x > 65535) {
      throw py::value_error("joint_indices: " + std::to_string(x) + " is outside [0, 65535]");
    }
  }
  return py::array_t<uint16_t, py::array::c_style | py::array::forcecast>::ensure(a);
}

py::object CanonJointWeights(const py::object& obj) {
  if (obj.is_none()) return py::none();
  py::array a = AsArray(obj, "joint_weights");
  RequireReal(a, "joint_weights");
  CheckShape(a, "joint_weights", {-1, -1}, "(V, k)");
  return py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(a);
}

py::object CanonMorphDisplacements(const py::object& obj, const char* name) {
  if (obj.is_none()) return py::none();
  CArrayD a = Float64Array(obj, name, {-1, -1, 3}, "(T, V, 3)");
  if (!std::all_of(a.data(), a.data() + a.size(), [](double x) { return std::isfinite(x); })) {
    throw py::value_error(std::string(name) + ": holds NaN or Inf");
  }
  return a;
}

py::object CanonMorphWeights(const py::object& obj) {
  if (obj.is_none()) return py::none();
  CArrayD a = Float64Array(obj, "morph_weights", {-1}, "(T,)");
  if (!std::all_of(a.data(), a.data() + a.size(), [](double x) { return std::isfinite(x); })) {
    throw py::value_error("morph_weights: holds NaN or Inf");
  }
  return a;
}

namespace {

// (T, V, 3) displacements from C++ targets (absent attributes as zeros), or None when no target has
// the attribute.
py::object MorphArrayFromCpp(const std::vector<MorphTarget>& targets, py::ssize_t v, MorphAttribute attribute) {
  auto of = [&](const MorphTarget& t) -> const Points3d& {
    return attribute == MorphAttribute::kPositions ? t.positions : t.normals;
  };
  if (std::none_of(targets.begin(), targets.end(), [&](const MorphTarget& t) { return of(t).rows() != 0; })) {
    return py::none();
  }
  const py::ssize_t n = static_cast<py::ssize_t>(targets.size());
  py::array_t<double> out({n, v, py::ssize_t{3}});
  double* data = out.mutable_data();
  std::fill(data, data + out.size(), 0.0);
  for (py::ssize_t t = 0; t < n; ++t) {
    const Points3d& d = of(targets[t]);
    if (d.rows() == v) std::copy(d.data(), d.data() + d.size(), data + t * v * 3);
  }
  return out;
}

// Fills `targets` (T entries) with one attribute from a (T, V, 3) array; an all-zero slice is no
// displacement (the writer treats the two alike).
void MorphArrayToCpp(const py::object& obj, py::ssize_t v, MorphAttribute attribute, const std::string& where,
                     std::vector<MorphTarget>* targets) {
  if (obj.is_none()) return;
  CArrayD a = obj.cast<CArrayD>();
  const char* name = attribute == MorphAttribute::kPositions ? ".morph_positions" : ".morph_normals";
  if (a.shape(1) != v) {
    throw py::value_error(where + name + ": " + std::to_string(a.shape(1)) + " vertices per target for " + std::to_string(v) +
                          " positions");
  }
  if (targets->empty()) targets->resize(static_cast<size_t>(a.shape(0)));
  if (static_cast<py::ssize_t>(targets->size()) != a.shape(0)) {
    throw py::value_error(where + ": morph_positions and morph_normals hold different numbers of targets");
  }
  for (py::ssize_t t = 0; t < a.shape(0); ++t) {
    const double* d = a.data() + t * v * 3;
    if (std::all_of(d, d + v * 3, [](double x) { return x == 0; })) continue;
    Points3d& out = attribute == MorphAttribute::kPositions ? (*targets)[t].positions : (*targets)[t].normals;
    out = Eigen::Map<const Points3d>(d, v, 3);
  }
}

py::list NewList(const py::object& items) {
  if (items.is_none()) return py::list();
  PyObject* l = PySequence_List(items.ptr());
  if (!l) throw py::error_already_set();
  return py::reinterpret_steal<py::list>(l);
}

template <typename T>
T& CastItem(const py::object& item, const std::string& where, const char* type_name) {
  if (!py::isinstance<T>(item)) {
    throw py::type_error(where + ": expected a rigsolve." + type_name + ", got " +
                         py::str(py::type::handle_of(item).attr("__name__")).cast<std::string>());
  }
  return item.cast<T&>();
}

std::string Plural(size_t n, const char* word) { return std::to_string(n) + " " + word + (n == 1 ? "" : "s"); }

// ---- C++ <-> Python documents --------------------------------------------------------------------

MeshPrimitive PrimitiveToCpp(const PyPrimitive& p, const std::string& where) {
  MeshPrimitive out;
  CArrayD pos = CanonPositions(p.positions).cast<CArrayD>();
  const py::ssize_t v = pos.shape(0);
  out.positions = Eigen::Map<const Points3d>(pos.data(), v, 3);
  py::object n = CanonNormals(p.normals);
  if (!n.is_none()) {
    CArrayD na = n.cast<CArrayD>();
    if (na.shape(0) != v) {
      throw py::value_error(where + ".normals: " + std::to_string(na.shape(0)) + " normals for " + std::to_string(v) +
                            " positions");
    }
    out.normals = Eigen::Map<const Points3d>(na.data(), v, 3);
  }
  py::object f = CanonFaces(p.faces);
  if (!f.is_none()) {
    auto fa = f.cast<py::array_t<int32_t, py::array::c_style>>();
    out.indices.assign(fa.data(), fa.data() + fa.size());
  }
  py::object ji = CanonJointIndices(p.joint_indices), jw = CanonJointWeights(p.joint_weights);
  if (ji.is_none() != jw.is_none()) {
    throw py::value_error(where + ": joint_indices and joint_weights must be given together");
  }
  if (!ji.is_none()) {
    auto ia = ji.cast<py::array_t<uint16_t, py::array::c_style>>();
    auto wa = jw.cast<py::array_t<float, py::array::c_style>>();
    if (ia.shape(0) != v || wa.shape(0) != v || ia.shape(1) != wa.shape(1)) {
      throw py::value_error(where + ": joint_indices " + ShapeString(ia) + " and joint_weights " + ShapeString(wa) +
                            " must both be (V, k) with V = " + std::to_string(v));
    }
    out.weights.influences = static_cast<int>(ia.shape(1));
    out.weights.joints.assign(ia.data(), ia.data() + ia.size());
    out.weights.weights.assign(wa.data(), wa.data() + wa.size());
  }
  MorphArrayToCpp(CanonMorphDisplacements(p.morph_positions, "morph_positions"), v, MorphAttribute::kPositions, where,
                  &out.morph_targets);
  MorphArrayToCpp(CanonMorphDisplacements(p.morph_normals, "morph_normals"), v, MorphAttribute::kNormals, where,
                  &out.morph_targets);
  out.influence_sets = p.influence_sets;
  out.source_primitive = p.source_primitive;
  return out;
}

PyPrimitive PrimitiveFromCpp(MeshPrimitive&& p) {
  PyPrimitive out;
  const py::ssize_t v = p.positions.rows();
  out.positions = AdoptArray<double>(std::move(p.positions), {v, 3});
  out.normals = p.normals.rows() > 0 ? py::object(AdoptArray<double>(std::move(p.normals), {v, 3})) : py::none();
  // Indices are < 2^26 (the reader's accessor limit), so the uint32 buffer is read as int32 in place.
  const py::ssize_t f = static_cast<py::ssize_t>(p.indices.size() / 3);
  out.faces = p.indices.empty() ? py::none() : py::object(AdoptArray<int32_t>(std::move(p.indices), {f, 3}));
  if (p.weights.influences > 0) {
    const py::ssize_t k = p.weights.influences;
    out.joint_indices = AdoptArray<uint16_t>(std::move(p.weights.joints), {v, k});
    out.joint_weights = AdoptArray<float>(std::move(p.weights.weights), {v, k});
  } else {
    out.joint_indices = py::none();
    out.joint_weights = py::none();
  }
  out.morph_positions = MorphArrayFromCpp(p.morph_targets, v, MorphAttribute::kPositions);
  out.morph_normals = MorphArrayFromCpp(p.morph_targets, v, MorphAttribute::kNormals);
  out.influence_sets = p.influence_sets;
  out.source_primitive = p.source_primitive;
  return out;
}

}  // namespace

PyDocument DocumentFromCpp(GltfDocument&& doc) {
  PyDocument out;
  for (Skin& s : doc.skins) {
    PySkin ps;
    ps.name = s.name;
    ps.skeleton = std::make_shared<Skeleton>(std::move(s.skeleton));
    const py::ssize_t n = static_cast<py::ssize_t>(s.joint_of_slot.size());
    ps.joint_of_slot = AdoptArray<int32_t>(std::move(s.joint_of_slot), {n});
    ps.source_skin = s.source_skin;
    out.skins.append(py::cast(std::move(ps)));
  }
  for (Mesh& m : doc.meshes) {
    PyMesh pm;
    pm.name = m.name;
    pm.skin = m.skin;
    pm.source_node = m.source_node;
    pm.source_mesh = m.source_mesh;
    const py::ssize_t targets = static_cast<py::ssize_t>(m.morph_weights.size());
    if (targets > 0) pm.morph_weights = AdoptArray<double>(std::move(m.morph_weights), {targets});
    pm.morph_target_names = std::move(m.morph_target_names);
    for (MeshPrimitive& p : m.primitives) pm.primitives.append(py::cast(PrimitiveFromCpp(std::move(p))));
    out.meshes.append(py::cast(std::move(pm)));
  }
  for (Animation& a : doc.animations) {
    ThrowIfError(a.Validate());  // sampling requires it; the reader already guarantees it
    out.animations.append(py::cast(std::make_shared<Animation>(std::move(a))));
  }
  for (Diagnostic& d : doc.diagnostics) out.diagnostics.append(py::cast(PyDiagnostic{d.code, d.message}));
  out.num_static_meshes = doc.num_static_meshes;
  out.source = std::move(doc.source);
  return out;
}

GltfDocument DocumentToCpp(const PyDocument& doc) {
  GltfDocument out;
  for (size_t i = 0; i < doc.skins.size(); ++i) {
    const std::string where = "skins[" + std::to_string(i) + "]";
    const PySkin& s = CastItem<PySkin>(doc.skins[i], where, "Skin");
    if (!s.skeleton) throw py::value_error(where + ": no skeleton");
    Skin cs;
    cs.name = s.name;
    cs.skeleton = *s.skeleton;
    if (!s.joint_of_slot.is_none()) {
      py::array_t<int64_t, py::array::c_style> slots =
          Int64Array(s.joint_of_slot, where + ".joint_of_slot", {-1}, "(S,)");
      for (py::ssize_t k = 0; k < slots.size(); ++k) cs.joint_of_slot.push_back(static_cast<int>(slots.data()[k]));
    }
    cs.source_skin = s.source_skin;
    out.skins.push_back(std::move(cs));
  }
  for (size_t i = 0; i < doc.meshes.size(); ++i) {
    const std::string where = "meshes[" + std::to_string(i) + "]";
    const PyMesh& m = CastItem<PyMesh>(doc.meshes[i], where, "Mesh");
    Mesh cm;
    cm.name = m.name;
    cm.skin = m.skin;
    cm.source_node = m.source_node;
    cm.source_mesh = m.source_mesh;
    py::object weights = CanonMorphWeights(m.morph_weights);
    if (!weights.is_none()) {
      CArrayD w = weights.cast<CArrayD>();
      cm.morph_weights.assign(w.data(), w.data() + w.size());
    }
    cm.morph_target_names = m.morph_target_names;
    for (size_t p = 0; p < m.primitives.size(); ++p) {
      const std::string pw = where + ".primitives[" + std::to_string(p) + "]";
      cm.primitives.push_back(PrimitiveToCpp(CastItem<PyPrimitive>(m.primitives[p], pw, "MeshPrimitive"), pw));
      // Targets a primitive holds no displacement for still count: as many as the mesh's weights.
      if (cm.primitives.back().morph_targets.empty()) cm.primitives.back().morph_targets.resize(cm.morph_weights.size());
    }
    out.meshes.push_back(std::move(cm));
  }
  for (size_t i = 0; i < doc.animations.size(); ++i) {
    const py::object& item = doc.animations[i];
    const std::string where = "animations[" + std::to_string(i) + "]";
    if (!py::isinstance<Animation>(item)) {
      throw py::type_error(where + ": expected a rigsolve.Animation, got " +
                           py::str(py::type::handle_of(item).attr("__name__")).cast<std::string>());
    }
    out.animations.push_back(item.cast<const Animation&>());
  }
  for (size_t i = 0; i < doc.diagnostics.size(); ++i) {
    const PyDiagnostic& d =
        CastItem<PyDiagnostic>(doc.diagnostics[i], "diagnostics[" + std::to_string(i) + "]", "Diagnostic");
    out.diagnostics.push_back({d.code, d.message});
  }
  out.num_static_meshes = doc.num_static_meshes;
  out.source = doc.source;
  return out;
}

namespace {

std::string FsPath(const py::object& path) {
  return py::str(py::module_::import("os").attr("fsdecode")(path)).cast<std::string>();
}

PyDocument ReadFile(const py::object& path, int64_t max_elements) {
  const std::string p = FsPath(path);
  GltfReadOptions options;
  options.max_accessor_elements = max_elements;
  std::optional<Result<GltfDocument>> r;
  {
    py::gil_scoped_release release;
    r.emplace(ReadGltf(p, options));
  }
  return DocumentFromCpp(ValueOrThrow(std::move(*r)));
}

PyDocument ReadBytes(py::buffer data, const std::string& base_dir, int64_t max_elements) {
  py::buffer_info info = data.request();
  if (info.ndim != 1 || info.itemsize != 1) throw py::type_error("data: expected bytes (a 1-D byte buffer)");
  GltfReadOptions options;
  options.max_accessor_elements = max_elements;
  std::optional<Result<GltfDocument>> r;
  {
    py::gil_scoped_release release;
    r.emplace(ReadGltfFromMemory(
        std::span<const uint8_t>(static_cast<const uint8_t*>(info.ptr), static_cast<size_t>(info.size)), base_dir,
        options));
  }
  return DocumentFromCpp(ValueOrThrow(std::move(*r)));
}

GltfWriteOptions WriteOptions(int influence_sets, const std::string& generator) {
  GltfWriteOptions o;
  o.influence_sets = influence_sets;
  o.generator = generator;
  return o;
}

// The writer's losses and repairs as Diagnostics, each also a UserWarning.
py::list Losses(const GltfWriteSummary& summary) {
  py::list out;
  for (const std::vector<Diagnostic>* list : {&summary.losses, &summary.repairs}) {
    for (const Diagnostic& d : *list) {
      if (PyErr_WarnEx(PyExc_UserWarning, (d.code + ": " + d.message).c_str(), 2) != 0) throw py::error_already_set();
      out.append(py::cast(PyDiagnostic{d.code, d.message}));
    }
  }
  return out;
}

py::list WriteFile(const py::object& path, const PyDocument& doc, int influence_sets, const std::string& generator) {
  const std::string p = FsPath(path);
  const GltfDocument cpp = DocumentToCpp(doc);
  const GltfWriteOptions options = WriteOptions(influence_sets, generator);
  Status s;
  GltfWriteSummary summary;
  {
    py::gil_scoped_release release;
    s = WriteGlb(p, cpp, options, &summary);
  }
  ThrowIfError(s);
  return Losses(summary);
}

py::bytes WriteBytes(const PyDocument& doc, int influence_sets, const std::string& generator) {
  const GltfDocument cpp = DocumentToCpp(doc);
  const GltfWriteOptions options = WriteOptions(influence_sets, generator);
  std::optional<Result<std::vector<uint8_t>>> r;
  {
    py::gil_scoped_release release;
    r.emplace(WriteGlbToMemory(cpp, options));
  }
  const std::vector<uint8_t> bytes = ValueOrThrow(std::move(*r));
  return py::bytes(reinterpret_cast<const char*>(bytes.data()), bytes.size());
}

// (F, 3) faces from 0-based uint32 corners: int32 in place when every index fits, else int64.
py::object FacesFromCpp(std::vector<uint32_t>&& indices) {
  const py::ssize_t f = static_cast<py::ssize_t>(indices.size() / 3);
  bool fits = true;
  for (uint32_t i : indices) fits = fits && i <= static_cast<uint32_t>(INT_MAX);
  if (fits) return AdoptArray<int32_t>(std::move(indices), {f, 3});
  py::array_t<int64_t> a({f, py::ssize_t{3}});
  std::copy(indices.begin(), indices.end(), a.mutable_data());
  return a;
}

std::vector<uint32_t> FacesToCpp(const py::object& faces, py::ssize_t num_vertices) {
  std::vector<uint32_t> out;
  if (faces.is_none()) return out;
  py::array_t<int64_t, py::array::c_style> f = Int64Array(faces, "faces", {-1, 3}, "(F, 3)");
  out.reserve(f.size());
  for (py::ssize_t i = 0; i < f.size(); ++i) {
    const int64_t x = f.data()[i];
    if (x < 0 || x >= num_vertices) {
      throw py::value_error("faces[" + std::to_string(i / 3) + ", " + std::to_string(i % 3) + "] = " + std::to_string(x) +
                            " is not a vertex index (V = " + std::to_string(num_vertices) + ")");
    }
    out.push_back(static_cast<uint32_t>(x));
  }
  return out;
}

ObjReadOptions ObjOptions(int64_t max_vertices, int64_t max_triangles) {
  ObjReadOptions o;
  o.max_vertices = max_vertices;
  o.max_triangles = max_triangles;
  return o;
}

ObjPrecision ParsePrecision(const std::string& p) {
  if (p == "float") return ObjPrecision::kFloat;
  if (p == "exact") return ObjPrecision::kExact;
  throw py::value_error("precision: '" + p + "' is not one of 'float', 'exact'");
}

// One skin's primitives as one mesh (mesh_sequence.h), numpy arrays.
struct PySkinnedMeshSet {
  py::object rest, joint_indices, joint_weights, faces, morph_positions, morph_weights;
  py::list parts;
  int document_vertices = 0;
};

}  // namespace

void BindIo(py::module_& m) {
  py::class_<PyDiagnostic>(m, "Diagnostic", "A spec violation or skipped feature noticed while reading a file.")
      .def(py::init([](std::string code, std::string message) {
             return PyDiagnostic{std::move(code), std::move(message)};
           }),
           py::arg("code"), py::arg("message"))
      .def_readonly("code", &PyDiagnostic::code, "A validator-like code, e.g. 'WEIGHTS_NON_NORMALIZED'.")
      .def_readonly("message", &PyDiagnostic::message)
      .def("__repr__", [](const PyDiagnostic& d) { return "Diagnostic('" + d.code + "', '" + d.message + "')"; });

  py::class_<PyPrimitive>(m, "MeshPrimitive", R"doc(
One triangle primitive of a mesh, as numpy arrays (assigning an array converts it to the dtype below,
copying only when it has another dtype or layout; reading gives the stored array, so in-place edits stick).

Attributes:
    positions: (V, 3) float64, bind-time model space (glTF POSITION), metres.
    normals: (V, 3) float64 unit normals, or None.
    faces: (F, 3) int32 triangle corner indices (counter-clockwise seen from outside), or None for a
        non-indexed primitive (vertices 3i, 3i+1, 3i+2 form triangle i).
    joint_indices: (V, k) uint16 skeleton joint indices (the skin's Skeleton order, not the file's
        joint slots), or None for a static primitive.
    joint_weights: (V, k) float32 weights (unused slots 0), or None.
    influence_sets: how many JOINTS_n / WEIGHTS_n pairs the file held (k = 4 * influence_sets).
    morph_positions: (T, V, 3) float64 morph-target POSITION displacements (glTF `targets`), or None;
        a target without them holds zeros. Applied before skinning with the mesh's morph_weights.
    morph_normals: (T, V, 3) float64 NORMAL displacements, or None.
)doc")
      .def(py::init([](const py::object& positions, const py::object& normals, const py::object& faces,
                       const py::object& ji, const py::object& jw, int influence_sets, const py::object& morph_positions,
                       const py::object& morph_normals) {
             PyPrimitive p;
             p.positions = CanonPositions(positions);
             p.normals = CanonNormals(normals);
             p.faces = CanonFaces(faces);
             p.joint_indices = CanonJointIndices(ji);
             p.joint_weights = CanonJointWeights(jw);
             p.influence_sets = influence_sets;
             p.morph_positions = CanonMorphDisplacements(morph_positions, "morph_positions");
             p.morph_normals = CanonMorphDisplacements(morph_normals, "morph_normals");
             return p;
           }),
           py::arg("positions"), py::arg("normals") = py::none(), py::arg("faces") = py::none(),
           py::arg("joint_indices") = py::none(), py::arg("joint_weights") = py::none(), py::arg("influence_sets") = 0,
           py::kw_only(), py::arg("morph_positions") = py::none(), py::arg("morph_normals") = py::none())
      .def_property(
          "morph_positions", [](const PyPrimitive& p) { return p.morph_positions; },
          [](PyPrimitive& p, const py::object& v) { p.morph_positions = CanonMorphDisplacements(v, "morph_positions"); },
          "(T, V, 3) float64 morph-target position displacements, or None.")
      .def_property(
          "morph_normals", [](const PyPrimitive& p) { return p.morph_normals; },
          [](PyPrimitive& p, const py::object& v) { p.morph_normals = CanonMorphDisplacements(v, "morph_normals"); },
          "(T, V, 3) float64 morph-target normal displacements, or None.")
      .def_property(
          "positions", [](const PyPrimitive& p) { return p.positions; },
          [](PyPrimitive& p, const py::object& v) { p.positions = CanonPositions(v); },
          "(V, 3) float64, bind-time model space, metres.")
      .def_property(
          "normals", [](const PyPrimitive& p) { return p.normals; },
          [](PyPrimitive& p, const py::object& v) { p.normals = CanonNormals(v); },
          "(V, 3) float64 unit normals, or None.")
      .def_property(
          "faces", [](const PyPrimitive& p) { return p.faces; },
          [](PyPrimitive& p, const py::object& v) { p.faces = CanonFaces(v); },
          "(F, 3) int32 triangle indices, or None.")
      .def_property(
          "joint_indices", [](const PyPrimitive& p) { return p.joint_indices; },
          [](PyPrimitive& p, const py::object& v) { p.joint_indices = CanonJointIndices(v); },
          "(V, k) uint16 skeleton joint indices, or None.")
      .def_property(
          "joint_weights", [](const PyPrimitive& p) { return p.joint_weights; },
          [](PyPrimitive& p, const py::object& v) { p.joint_weights = CanonJointWeights(v); },
          "(V, k) float32 weights, or None.")
      .def_readwrite("influence_sets", &PyPrimitive::influence_sets)
      .def_property_readonly(
          "num_vertices", [](const PyPrimitive& p) { return p.positions.cast<py::array>().shape(0); }, "V.")
      .def(
          "dense_weights",
          [](const PyPrimitive& p, int num_joints) {
            if (p.joint_indices.is_none()) throw py::value_error("dense_weights: the primitive has no weights");
            return DenseWeights(p.joint_indices, p.joint_weights, num_joints);
          },
          py::arg("num_joints"), "The weights as a dense (V, num_joints) float64 matrix (see rigsolve.dense_weights).")
      .def("__repr__", [](const PyPrimitive& p) {
        const py::ssize_t v = p.positions.cast<py::array>().shape(0);
        std::string r = "MeshPrimitive(" + std::to_string(v) + " vertices";
        if (!p.faces.is_none()) r += ", " + std::to_string(p.faces.cast<py::array>().shape(0)) + " triangles";
        if (!p.joint_indices.is_none()) r += ", k=" + std::to_string(p.joint_indices.cast<py::array>().shape(1));
        return r + ")";
      });

  py::class_<PyMesh>(m, "Mesh", R"doc(
A mesh: primitives (a list of MeshPrimitive, edited in place) and the index of its skin in
GltfDocument.skins (-1: a static mesh, already in model space).

Morph targets: morph_weights, (T,) float64 default weights (the glTF node's `weights`, else the mesh's,
else zeros) or None for a mesh without targets; an animation's weights channel for the mesh's node
overrides them (Animation.sample_morph_weights). morph_target_names: the mesh's extras.targetNames
(assign a new list to change them).
)doc")
      .def(py::init([](std::string name, int skin, const py::object& primitives, const py::object& morph_weights,
                       std::vector<std::string> names) {
             PyMesh m{std::move(name), skin, NewList(primitives)};
             m.morph_weights = CanonMorphWeights(morph_weights);
             m.morph_target_names = std::move(names);
             return m;
           }),
           py::arg("name") = "", py::arg("skin") = -1, py::arg("primitives") = py::none(), py::kw_only(),
           py::arg("morph_weights") = py::none(), py::arg("morph_target_names") = std::vector<std::string>{})
      .def_property(
          "morph_weights", [](const PyMesh& m) { return m.morph_weights; },
          [](PyMesh& m, const py::object& v) { m.morph_weights = CanonMorphWeights(v); },
          "(T,) float64 default morph weights, or None.")
      .def_readwrite("morph_target_names", &PyMesh::morph_target_names, "list[str]: extras.targetNames.")
      .def_property_readonly("source_node", [](const PyMesh& m) { return m.source_node; },
                             "The glTF node the mesh was read from (the target of its weights channels), or -1.")
      .def_readwrite("name", &PyMesh::name)
      .def_readwrite("skin", &PyMesh::skin, "Index into GltfDocument.skins, or -1.")
      .def_property(
          "primitives", [](const PyMesh& m) { return m.primitives; },
          [](PyMesh& m, const py::object& v) { m.primitives = NewList(v); }, "list[MeshPrimitive].")
      .def("__repr__", [](const PyMesh& m) {
        return "Mesh('" + m.name + "', skin=" + std::to_string(m.skin) + ", " +
               Plural(m.primitives.size(), "primitive") + ")";
      });

  py::class_<PySkin>(m, "Skin", R"doc(
A skin: its Skeleton (the glTF skin's joints plus the non-joint ancestors between them and the scene
root, depth-first; skeleton.source_indices are glTF node indices) and, for each skin.joints slot of the
file, its skeleton joint (joint_of_slot, (S,) int32; empty for skins built in Python).
)doc")
      .def(py::init([](std::string name, std::shared_ptr<Skeleton> skeleton, const py::object& joint_of_slot) {
             if (!skeleton) throw py::type_error("skeleton: expected a rigsolve.Skeleton, got None");
             py::object slots =
                 joint_of_slot.is_none()
                     ? py::object(py::array_t<int32_t>({py::ssize_t{0}}))
                     : py::object(py::array_t<int32_t, py::array::c_style | py::array::forcecast>::ensure(
                           Int64Array(joint_of_slot, "joint_of_slot", {-1}, "(S,)")));
             return PySkin{std::move(name), std::move(skeleton), slots};
           }),
           py::arg("name"), py::arg("skeleton"), py::arg("joint_of_slot") = py::none())
      .def_readwrite("name", &PySkin::name)
      .def_property(
          "skeleton", [](const PySkin& s) { return s.skeleton; },
          [](PySkin& s, std::shared_ptr<Skeleton> k) {
            if (!k) throw py::type_error("skeleton: expected a rigsolve.Skeleton, got None");
            s.skeleton = std::move(k);
          },
          "The Skeleton.")
      .def_property_readonly(
          "joint_of_slot", [](const PySkin& s) { return s.joint_of_slot; },
          "(S,) int32: the skeleton joint of each glTF skin.joints slot.")
      .def("__repr__", [](const PySkin& s) {
        return "Skin('" + s.name + "', " + Plural(s.skeleton ? s.skeleton->num_joints() : 0, "joint") + ")";
      });

  py::class_<PyDocument>(m, "GltfDocument", R"doc(
What rigsolve reads from and writes to glTF: skins (list[Skin]), meshes (list[Mesh]), animations
(list[Animation]), diagnostics (list[Diagnostic]) and the number of static meshes the reader skipped.
The lists are edited in place (doc.meshes.append(...)).
)doc")
      .def(py::init([](const py::object& skins, const py::object& meshes, const py::object& animations,
                       const py::object& diagnostics) {
             return PyDocument{NewList(skins), NewList(meshes), NewList(animations), NewList(diagnostics), 0, nullptr};
           }),
           py::arg("skins") = py::none(), py::arg("meshes") = py::none(), py::arg("animations") = py::none(),
           py::arg("diagnostics") = py::none())
      .def_property(
          "skins", [](const PyDocument& d) { return d.skins; },
          [](PyDocument& d, const py::object& v) { d.skins = NewList(v); }, "list[Skin].")
      .def_property(
          "meshes", [](const PyDocument& d) { return d.meshes; },
          [](PyDocument& d, const py::object& v) { d.meshes = NewList(v); }, "list[Mesh].")
      .def_property(
          "animations", [](const PyDocument& d) { return d.animations; },
          [](PyDocument& d, const py::object& v) { d.animations = NewList(v); }, "list[Animation].")
      .def_property(
          "diagnostics", [](const PyDocument& d) { return d.diagnostics; },
          [](PyDocument& d, const py::object& v) { d.diagnostics = NewList(v); }, "list[Diagnostic] (from the reader).")
      .def_readwrite("num_static_meshes", &PyDocument::num_static_meshes,
                     "Mesh instances without a skin in the file (not read).")
      .def("__repr__", [](const PyDocument& d) {
        return "GltfDocument(" + Plural(d.skins.size(), "skin") + ", " + Plural(d.meshes.size(), "mesh") + ", " +
               Plural(d.animations.size(), "animation") + ", " + Plural(d.diagnostics.size(), "diagnostic") + ")";
      });

  const GltfReadOptions read_defaults;
  m.def("read_gltf", &ReadFile, py::arg("path"), py::kw_only(),
        py::arg("max_accessor_elements") = read_defaults.max_accessor_elements, R"doc(
Reads a .gltf or .glb file (skins, skinned meshes, animations).

Args:
    path: a str or os.PathLike.
    max_accessor_elements: upper bound on elements in one accessor, checked before allocating.

Returns:
    A GltfDocument. Positions are bind-time model space (the skinned mesh node's own transform is
    ignored, as the spec requires), joint indices are skeleton joint indices, quaternions x, y, z, w.

Raises:
    RuntimeError: an unreadable, truncated or corrupt file (io_error, data_loss).
    ValueError: invalid content (indices out of range, NaN/Inf, cycles, ...). The message names the
        file and the item.

The GIL is released while the file is read and parsed.
)doc");
  m.def("read_gltf_bytes", &ReadBytes, py::arg("data"), py::arg("base_dir") = "", py::kw_only(),
        py::arg("max_accessor_elements") = read_defaults.max_accessor_elements,
        "Reads a glTF document from bytes (.glb or .gltf JSON); base_dir resolves external buffer URIs\n"
        "(empty: external URIs are an error). See read_gltf.");

  const GltfWriteOptions write_defaults;
  m.def("write_glb", &WriteFile, py::arg("path"), py::arg("document"), py::kw_only(),
        py::arg("influence_sets") = write_defaults.influence_sets, py::arg("generator") = write_defaults.generator,
        R"doc(
Writes a document as a .glb that passes the Khronos validator (written to a temporary file beside
`path`, then renamed into place). A document from read_gltf is written by editing the file it was read
from: materials, textures, UV sets, unskinned meshes, morph targets, cameras, lights, extensions and
extras pass through as they were, and only what the document changed (weights, positions, normals,
joint transforms, animations) is replaced. Meshes or skins the file did not have, or another vertex
count, make it write a new file from the document alone: each kind of part lost is then returned and
warned about (UserWarning).

Args:
    path: a str or os.PathLike.
    document: a GltfDocument.
    influence_sets: JOINTS_n / WEIGHTS_n sets per vertex (1-16): the top 4 * influence_sets weights of
        each vertex, renormalised.
    generator: the asset.generator string (new files only; an edited file keeps its own).

Returns:
    list[Diagnostic]: what of the source file could not be carried, and what the writer repaired
        (weights not summing to one, written renormalised); empty when the file passed through whole.

Raises:
    ValueError: invalid content (NaN, a skinned primitive without weights, a vertex whose weights are all
        zero, indices out of range, ...); TypeError: a list item of the wrong type; RuntimeError: the OS
        refused the write.
)doc");
  m.def("write_glb_bytes", &WriteBytes, py::arg("document"), py::kw_only(),
        py::arg("influence_sets") = write_defaults.influence_sets, py::arg("generator") = write_defaults.generator,
        "The bytes write_glb would write.");

  const SampleCharacterOptions sc;
  m.def(
      "sample_character",
      [](int num_bones, double length, double radius, int rings_per_bone, int segments, double bend_radians,
         int num_frames, double fps) {
        SampleCharacterOptions o;
        o.num_bones = num_bones;
        o.length = length;
        o.radius = radius;
        o.rings_per_bone = rings_per_bone;
        o.segments = segments;
        o.bend_radians = bend_radians;
        o.num_frames = num_frames;
        o.fps = fps;
        std::optional<Result<GltfDocument>> r;
        {
          py::gil_scoped_release release;
          r.emplace(MakeSampleCharacter(o));
        }
        return DocumentFromCpp(ValueOrThrow(std::move(*r)));
      },
      py::kw_only(), py::arg("num_bones") = sc.num_bones, py::arg("length") = sc.length, py::arg("radius") = sc.radius,
      py::arg("rings_per_bone") = sc.rings_per_bone, py::arg("segments") = sc.segments,
      py::arg("bend_radians") = sc.bend_radians, py::arg("num_frames") = sc.num_frames, py::arg("fps") = sc.fps, R"doc(
A generated rigged character: a capped cylinder (radius, length in metres, along +Y) skinned to a chain
of num_bones joints 'bone_0' (root, at the origin) ... and one LINEAR animation 'bend' (num_frames keys
at fps; each joint rotates about its local Z by bend_radians * sin(2 pi f / (num_frames - 1))).

Returns:
    A GltfDocument with skins[0], meshes[0] (one primitive: positions, normals, faces, k = 4 weights with
    at most two non-zero, summing to one) and animations[0].
)doc");

  // ---- OBJ and mesh sequences ----
  const ObjReadOptions obj_defaults;
  m.def(
      "read_obj",
      [](const py::object& path, int64_t max_vertices, int64_t max_triangles) {
        const std::string p = FsPath(path);
        const ObjReadOptions o = ObjOptions(max_vertices, max_triangles);
        std::optional<Result<ObjMesh>> r;
        {
          py::gil_scoped_release release;
          r.emplace(ReadObj(p, o));
        }
        ObjMesh mesh = ValueOrThrow(std::move(*r));
        const py::ssize_t v = mesh.positions.rows();
        return py::make_tuple(AdoptArray<double>(std::move(mesh.positions), {v, 3}), FacesFromCpp(std::move(mesh.indices)));
      },
      py::arg("path"), py::kw_only(), py::arg("max_vertices") = obj_defaults.max_vertices,
      py::arg("max_triangles") = obj_defaults.max_triangles, R"doc(
Reads a Wavefront OBJ file: vertex positions and triangles only (obj.h).

Returns:
    (positions, faces): (V, 3) float64 in the file's space and units (rigsolve writes glTF model space,
    metres) and (F, 3) int32 0-based triangle corners (polygons fan-triangulated; (0, 3) when the file
    has no faces).

Raises:
    ValueError: invalid content (NaN, index 0, too many vertices, a face index out of range), the message
        "PATH:LINE: ..."; RuntimeError: text that is not OBJ (data_loss) or a file that cannot be read.

The GIL is released while the file is read.
)doc");
  const ObjWriteOptions obj_write;
  m.def(
      "write_obj",
      [](const py::object& path, const py::object& positions, const py::object& faces, const std::string& precision,
         const std::string& comment) {
        const std::string p = FsPath(path);
        CArrayD pos = Float64Array(positions, "positions", {-1, 3}, "(V, 3)");
        const Points3d points = Eigen::Map<const Points3d>(pos.data(), pos.shape(0), 3);
        const std::vector<uint32_t> indices = FacesToCpp(faces, pos.shape(0));
        ObjWriteOptions o;
        o.precision = ParsePrecision(precision);
        o.comment = comment;
        Status s;
        {
          py::gil_scoped_release release;
          s = WriteObj(p, points, indices, o);
        }
        ThrowIfError(s);
      },
      py::arg("path"), py::arg("positions"), py::arg("faces") = py::none(), py::kw_only(),
      py::arg("precision") = obj_write.precision == ObjPrecision::kExact ? "exact" : "float",
      py::arg("comment") = obj_write.comment, R"doc(
Writes (V, 3) positions and (F, 3) 0-based triangle corners (None: no faces, a point set) as OBJ,
to a temporary file beside `path`, then renamed into place.

Args:
    precision: 'float' (%.9g: exact once rounded to float32) or 'exact' (shortest text that reads back
        as the same float64).
    comment: written first as '#' lines when not empty.

Raises:
    ValueError: NaN/Inf positions, a face index out of range; RuntimeError: the OS refused the write.
)doc");
  m.def(
      "read_mesh_sequence",
      [](const std::string& pattern, int expected_vertices, int64_t max_vertices, int64_t max_triangles) {
        const ObjReadOptions o = ObjOptions(max_vertices, max_triangles);
        std::optional<Result<MeshSequence>> r;
        {
          py::gil_scoped_release release;
          r.emplace(ReadMeshSequence(pattern, expected_vertices, o));
        }
        MeshSequence seq = ValueOrThrow(std::move(*r));
        const py::ssize_t f = static_cast<py::ssize_t>(seq.frames.size());
        const py::ssize_t v = f > 0 ? seq.frames[0].rows() : 0;
        py::array_t<double> frames({f, v, py::ssize_t{3}});
        for (py::ssize_t i = 0; i < f; ++i) {
          std::copy(seq.frames[i].data(), seq.frames[i].data() + v * 3, frames.mutable_data() + i * v * 3);
        }
        return py::make_tuple(seq.files, frames, FacesFromCpp(std::move(seq.indices)));
      },
      py::arg("pattern"), py::arg("expected_vertices") = -1, py::kw_only(),
      py::arg("max_vertices") = obj_defaults.max_vertices, py::arg("max_triangles") = obj_defaults.max_triangles,
      R"doc(
Reads a numbered sequence of OBJ frames (mesh_sequence.h): `pattern` with *, ? or [...] in the file
name part ("scan/frame_*.obj"), matched files taken in natural order (frame2 before frame10).

Args:
    expected_vertices: every frame must have this many vertices (-1: as many as the first).

Returns:
    (files, frames, faces): list[str] paths, (F, V, 3) float64 positions (PoseFitter.fit's input) and
    the first frame's (T, 3) int32 triangles.

Raises:
    ValueError: no file matches (not_found), a frame with another vertex count, invalid OBJ content
        (the message names the file and line); RuntimeError: unreadable files or text that is not OBJ.
)doc");

  py::class_<PySkinnedMeshSet>(m, "SkinnedMeshSet", R"doc(
Every primitive of every mesh bound to one skin, as one mesh (gather_skinned_meshes): the character a
PoseFitter takes, in the vertex order of `rigsolve pose -o OUT.obj` frames.

Attributes:
    rest: (V, 3) float64 bind-time model space, metres.
    joint_indices: (V, k) uint16 skeleton joint indices; joint_weights: (V, k) float32 (padded slots
        joint 0, weight 0).
    faces: (F, 3) int32 corners into rest.
    parts: list of dicts {mesh, primitive, first_vertex, num_vertices, document_first_vertex}.
    document_vertices: rows of a `pose -o` frame (every mesh of the document).
    morph_positions: (T, V, 3) float64: every morph target of every gathered mesh, displacing that
        mesh's rows only; morph_weights: (T,) their default weights. The character as the file shows it
        at rest is rest + sum_t w_t morph_positions[t] (rigsolve.apply_morph_targets); PoseFitter takes
        them as morph_positions= / morph_weights=.
)doc")
      .def_readonly("morph_positions", &PySkinnedMeshSet::morph_positions)
      .def_readonly("morph_weights", &PySkinnedMeshSet::morph_weights)
      .def_readonly("rest", &PySkinnedMeshSet::rest)
      .def_readonly("joint_indices", &PySkinnedMeshSet::joint_indices)
      .def_readonly("joint_weights", &PySkinnedMeshSet::joint_weights)
      .def_readonly("faces", &PySkinnedMeshSet::faces)
      .def_readonly("parts", &PySkinnedMeshSet::parts)
      .def_readonly("document_vertices", &PySkinnedMeshSet::document_vertices)
      .def("__repr__", [](const PySkinnedMeshSet& s) {
        return "SkinnedMeshSet(" + std::to_string(s.rest.cast<py::array>().shape(0)) + " vertices, " +
               Plural(s.parts.size(), "part") + ")";
      });
  m.def(
      "gather_skinned_meshes",
      [](const PyDocument& doc, int skin) {
        const GltfDocument cpp = DocumentToCpp(doc);
        SkinnedMeshSet set = ValueOrThrow(GatherSkinnedMeshes(cpp, skin));
        PySkinnedMeshSet out;
        const py::ssize_t v = set.rest.rows(), k = set.weights.influences;
        out.rest = AdoptArray<double>(std::move(set.rest), {v, 3});
        out.joint_indices = AdoptArray<uint16_t>(std::move(set.weights.joints), {v, k});
        out.joint_weights = AdoptArray<float>(std::move(set.weights.weights), {v, k});
        out.faces = FacesFromCpp(std::move(set.indices));
        for (const SkinnedMeshSet::Part& p : set.parts) {
          py::dict d;
          d["mesh"] = p.mesh;
          d["primitive"] = p.primitive;
          d["first_vertex"] = p.first_vertex;
          d["num_vertices"] = p.num_vertices;
          d["document_first_vertex"] = p.document_first_vertex;
          out.parts.append(d);
        }
        out.document_vertices = set.document_vertices;
        const py::ssize_t t = static_cast<py::ssize_t>(set.morph_targets.size());
        py::array_t<double> morph({t, v, py::ssize_t{3}});
        for (py::ssize_t i = 0; i < t; ++i) {
          const Points3d& d = set.morph_targets[i].positions;
          std::copy(d.data(), d.data() + d.size(), morph.mutable_data() + i * v * 3);
        }
        out.morph_positions = morph;
        out.morph_weights = AdoptArray<double>(std::move(set.morph_weights), {t});
        return out;
      },
      py::arg("document"), py::arg("skin") = 0, R"doc(
Every primitive of every mesh bound to doc.skins[skin], concatenated in document order, as a
SkinnedMeshSet: rest (V, 3), joint_indices / joint_weights (V, k), faces (F, 3).

Raises:
    ValueError: skin out of range, no mesh bound to it (not_found), a bound primitive without weights or
        with inconsistent counts (the C++ message).
)doc");
}

}  // namespace rigsolve::python
