// The batch skinning kernels (skinning_job.h) against the per-vertex templates (vertex_transform.h,
// dqs.h, cor.h): every method, influence count 1..8, float and double, packed / interleaved / planar
// streams, with and without normals, on every instruction-set path this CPU runs. Then Validate()'s
// rejections, in-place runs, RunParallel's bitwise equality, and the influence-count partition.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cstring>
#include <limits>
#include <random>
#include <string>
#include <thread>
#include <tuple>
#include <vector>

#include "common/test_rigs.h"
#include "rigsolve/skin/cor.h"
#include "rigsolve/skin/dqs.h"
#include "rigsolve/skin/rigid_stretch.h"
#include "rigsolve/skin/skinning_job.h"
#include "rigsolve/skin/vertex_transform.h"

namespace rigsolve {
namespace {

using Eigen::Vector3d;
using internal::SkinningIsa;

constexpr SkinningMethod kAllMethods[] = {SkinningMethod::kLbs, SkinningMethod::kDqs, SkinningMethod::kCor,
                                          SkinningMethod::kBlend};
constexpr SkinningIsa kAllIsas[] = {SkinningIsa::kBaseline, SkinningIsa::kAvx2, SkinningIsa::kAvx512};

// Restores automatic dispatch when a test ends, whatever it forced.
struct IsaGuard {
  ~IsaGuard() { internal::ClearIsaOverride(); }
};

std::vector<SkinningIsa> SupportedIsas() {
  std::vector<SkinningIsa> out;
  for (SkinningIsa isa : kAllIsas) {
    if (internal::IsaSupported(isa)) out.push_back(isa);
  }
  return out;
}

// J skinning matrices: rigid ones, non-uniformly scaled ones, and one scaled to zero along an axis
// (singular: rigid_stretch.h gives R = I, S = A).
std::vector<Affine3<double>> RandomSkinning(std::mt19937& rng, int num_joints) {
  std::vector<Affine3<double>> m(num_joints);
  for (int j = 0; j < num_joints; ++j) {
    m[j] = testing::RandomLocal(rng, j % 3 == 1).ToAffine();
  }
  if (num_joints > 5) {
    Transform<double> flat = testing::RandomRigid(rng);
    flat.scale = Vector3d(1, 0, 1);
    m[5] = flat.ToAffine();
  }
  return m;
}

// A mesh of V vertices with k influences each (V x k, stride kStride values so that every k fits),
// normals, CoR centres and blend factors.
struct Mesh {
  static constexpr int kStride = 8;
  int num_vertices = 0;
  int k = 0;
  std::vector<double> positions, normals, centres;  // V x 3
  std::vector<uint16_t> joints;                     // V x kStride
  std::vector<float> weights;                       // V x kStride
  std::vector<uint16_t> packed_joints;              // the same, V x k (no gaps between vertices)
  std::vector<float> packed_weights;
  std::vector<float> blend;                         // V
};

Mesh RandomMesh(std::mt19937& rng, int num_vertices, int k, int num_joints) {
  Mesh m;
  m.num_vertices = num_vertices;
  m.k = k;
  std::uniform_real_distribution<double> u(0, 1);
  for (int v = 0; v < num_vertices; ++v) {
    const Vector3d p = testing::RandomVector(rng, -1, 1);
    const Vector3d n = testing::RandomVector(rng, -1, 1).normalized();
    const Vector3d c = p + testing::RandomVector(rng, -0.2, 0.2);
    for (int i = 0; i < 3; ++i) {
      m.positions.push_back(p[i]);
      m.normals.push_back(n[i]);
      m.centres.push_back(c[i]);
    }
    std::vector<int> perm(num_joints);
    for (int j = 0; j < num_joints; ++j) perm[j] = j;
    std::shuffle(perm.begin(), perm.end(), rng);
    float sum = 0;
    float w[Mesh::kStride] = {};
    for (int i = 0; i < k; ++i) {
      w[i] = static_cast<float>(0.05 + u(rng));
      sum += w[i];
    }
    // Now and then an unused slot (zero weight), sometimes with an index past the palette.
    if (k > 1 && v % 7 == 3) {
      sum -= w[k - 1];
      w[k - 1] = 0;
    }
    for (int i = 0; i < Mesh::kStride; ++i) {
      const bool unused_past_end = i == k - 1 && w[i] == 0 && v % 2 == 1;
      m.joints.push_back(static_cast<uint16_t>(i < k ? (unused_past_end ? 60000 : perm[i]) : 0));
      m.weights.push_back(i < k ? w[i] / sum : 0.0f);
    }
    m.blend.push_back(static_cast<float>(u(rng)));
  }
  for (int v = 0; v < num_vertices; ++v) {
    for (int i = 0; i < k; ++i) {
      m.packed_joints.push_back(m.joints[v * Mesh::kStride + i]);
      m.packed_weights.push_back(m.weights[v * Mesh::kStride + i]);
    }
  }
  return m;
}

// Sets every weight of every 13th vertex to zero: the kernels' stand-in pivot path (a caller's error
// that must still give what the templates give).
void ZeroSomeWeightRows(Mesh* m) {
  for (int v = 6; v < m->num_vertices; v += 13) {
    for (int i = 0; i < m->k; ++i) m->weights[v * Mesh::kStride + i] = m->packed_weights[v * m->k + i] = 0.0f;
  }
}

// Scales the weights of every 17th vertex by 1e-9: the blended real part's squared norm (~1e-18) falls
// below the guard, so DQS, CoR and blend take the pivot's parts (the kernels' degenerate-lane redo).
void ShrinkSomeWeightRows(Mesh* m) {
  for (int v = 3; v < m->num_vertices; v += 17) {
    for (int i = 0; i < m->k; ++i) {
      m->weights[v * Mesh::kStride + i] *= 1e-9f;
      m->packed_weights[v * m->k + i] *= 1e-9f;
    }
  }
}

// The reference: the per-vertex templates in double.
struct Reference {
  std::vector<Vector3d> positions, normals;
};

Reference ReferenceSkin(SkinningMethod method, const std::vector<Affine3<double>>& skinning, const Mesh& m) {
  std::vector<JointRigidStretch<double>> split;
  for (const auto& s : skinning) split.push_back(SplitRigidStretch<double>(s));
  Reference r;
  for (int v = 0; v < m.num_vertices; ++v) {
    const uint16_t* idx = &m.joints[v * Mesh::kStride];
    const float* w = &m.weights[v * Mesh::kStride];
    const Vector3d p(&m.positions[3 * v]), n(&m.normals[3 * v]), c(&m.centres[3 * v]);
    Affine3<double> a;
    switch (method) {
      case SkinningMethod::kLbs: a = LbsVertexTransform<double, float>(skinning, idx, w, m.k); break;
      case SkinningMethod::kDqs: a = DqsVertexTransform<double, float>(split, idx, w, m.k); break;
      case SkinningMethod::kCor: a = CorVertexTransform<double, float>(skinning, split, idx, w, m.k, c); break;
      case SkinningMethod::kBlend: {
        const double b = m.blend[v];
        a.matrix() = LbsVertexTransform<double, float>(skinning, idx, w, m.k).matrix() * (1 - b) +
                     DqsVertexTransform<double, float>(split, idx, w, m.k).matrix() * b;
        break;
      }
    }
    r.positions.push_back(ApplyPoint<double>(a, p));
    r.normals.push_back(ApplyNormal<double>(m.k > 0 ? a : a, n));
  }
  return r;
}

enum class Layout { kPacked, kInterleaved, kPlanar };
const char* LayoutName(Layout l) {
  return l == Layout::kPacked ? "packed" : l == Layout::kInterleaved ? "interleaved" : "planar";
}

// Vertex buffers of T in one of the layouts, plus the streams that address them.
template <typename T>
struct Buffers {
  std::vector<T> in, out;       // positions and normals (and centres), laid out per `layout`
  Vec3Stream<const T> pos, nrm, cen;
  Vec3Stream<T> opos, onrm;
};

template <typename T>
Buffers<T> MakeBuffers(const Mesh& m, Layout layout) {
  Buffers<T> b;
  const size_t n = m.num_vertices;
  // Per vertex: position, normal, centre. Interleaved: 10 values per vertex (one of padding).
  const size_t per = layout == Layout::kInterleaved ? 10 : 9;
  b.in.assign(n * per, T(0));
  b.out.assign(n * per, T(-7));
  auto stream = [&](std::vector<T>& buf, int which) {
    Vec3Stream<T> s;
    switch (layout) {
      case Layout::kPacked:  // three V x 3 arrays one after the other
        s = Vec3Stream<T>::Packed(buf.data() + which * 3 * n, n);
        break;
      case Layout::kInterleaved:  // p n c pad per vertex
        s = {buf.data() + 3 * which, n, per * sizeof(T), sizeof(T)};
        break;
      case Layout::kPlanar:  // x[] y[] z[] per attribute
        s = Vec3Stream<T>::Planar(buf.data() + which * 3 * n, n);
        break;
    }
    return s;
  };
  const Vec3Stream<T> ip = stream(b.in, 0), in_ = stream(b.in, 1), ic = stream(b.in, 2);
  for (size_t v = 0; v < n; ++v) {
    for (int c = 0; c < 3; ++c) {
      auto put = [&](const Vec3Stream<T>& s, double value) {
        *reinterpret_cast<T*>(reinterpret_cast<char*>(s.data) + v * s.stride + c * s.component_stride) = T(value);
      };
      put(ip, m.positions[3 * v + c]);
      put(in_, m.normals[3 * v + c]);
      put(ic, m.centres[3 * v + c]);
    }
  }
  b.pos = {ip.data, ip.size, ip.stride, ip.component_stride};
  b.nrm = {in_.data, in_.size, in_.stride, in_.component_stride};
  b.cen = {ic.data, ic.size, ic.stride, ic.component_stride};
  b.opos = stream(b.out, 0);
  b.onrm = stream(b.out, 1);
  return b;
}

template <typename T>
Vector3d Read(const Vec3Stream<T>& s, size_t v) {
  const char* p = reinterpret_cast<const char*>(s.data) + v * s.stride;
  return Vector3d(*reinterpret_cast<const T*>(p), *reinterpret_cast<const T*>(p + s.component_stride),
                  *reinterpret_cast<const T*>(p + 2 * s.component_stride));
}

// packed_influences: indices and weights as V x k arrays (the kernels' packed fast path), else with
// the mesh's stride of kStride values.
template <typename T>
SkinningJob<T> MakeJob(SkinningMethod method, const SkinningPalette<T>& palette, const Mesh& m, Buffers<T>& b,
                       bool normals, bool packed_influences = false) {
  SkinningJob<T> job;
  job.method = method;
  job.influences = m.k;
  job.palette = &palette;
  job.begin = 0;
  job.end = m.num_vertices;
  job.in_positions = b.pos;
  job.out_positions = b.opos;
  if (normals) {
    job.in_normals = b.nrm;
    job.out_normals = b.onrm;
  }
  const size_t nv = static_cast<size_t>(m.num_vertices);
  if (packed_influences) {
    job.joint_indices = {m.packed_joints.data(), nv, m.k * sizeof(uint16_t)};
    job.joint_weights = {m.packed_weights.data(), nv, m.k * sizeof(float)};
  } else {
    job.joint_indices = {m.joints.data(), nv, Mesh::kStride * sizeof(uint16_t)};
    job.joint_weights = {m.weights.data(), nv, Mesh::kStride * sizeof(float)};
  }
  job.cor_centres = b.cen;
  job.blend_factors = {m.blend.data(), static_cast<size_t>(m.num_vertices), sizeof(float)};
  return job;
}

// Position tolerance relative to the scene (unit cube, translations up to ~2), and for unit normals.
template <typename T>
constexpr double Tolerance() {
  return sizeof(T) == 4 ? 2e-5 : 1e-11;
}

// J rigid skinning matrices (no scale or shear): the palette's identity-stretch fast path.
std::vector<Affine3<double>> RandomRigidSkinning(std::mt19937& rng, int num_joints) {
  std::vector<Affine3<double>> m(num_joints);
  for (int j = 0; j < num_joints; ++j) m[j] = testing::RandomRigid(rng).ToAffine();
  return m;
}

// A rotation of at most max_degrees about a random axis.
Eigen::Quaterniond RandomSmallRotation(std::mt19937& rng, double max_degrees) {
  std::uniform_real_distribution<double> u(0, 1);
  return Eigen::Quaterniond(Eigen::AngleAxisd(max_degrees * testing::kPi / 180 * u(rng),
                                              testing::RandomVector(rng).normalized()));
}

// The same matrices with every rotation replaced by one within 50° of a common rotation (itself within
// 40° of the identity): every two within 100° of each other, so that SkinningPalette::one_hemisphere()
// holds. Each joint's linear part keeps its stretch (A = R S becomes R' S); a singular one becomes R'
// times a flattening diag(1, 0.3, 1), so that every stretch is symmetric and the float kernels blend
// directly (direct_rigid_blend()).
std::vector<Affine3<double>> CoherentRotations(std::mt19937& rng, std::vector<Affine3<double>> m) {
  const Eigen::Quaterniond base = RandomSmallRotation(rng, 40);
  for (Affine3<double>& a : m) {
    const JointRigidStretch<double> split = SplitRigidStretch<double>(a);
    const Eigen::Matrix3d r = (base * RandomSmallRotation(rng, 50)).toRotationMatrix();
    a.linear() = r * (split.stretch.determinant() > 1e-9 ? split.stretch : Eigen::Vector3d(1, 0.3, 1).asDiagonal().toDenseMatrix());
  }
  return m;
}

// rigid: every joint rigid, so DQS / CoR / blend skip the stretch blend (identity_stretch()); else
// rigid, scaled and singular joints mixed, so that they carry it. coherent: rotations in one hemisphere
// (one_hemisphere(): the float kernels' direct blend); else drawn uniformly (signs to align).
template <typename T>
void ExpectKernelMatchesTemplates(bool rigid, bool coherent = false) {
  IsaGuard guard;
  std::mt19937 rng(20240613);
  const int num_joints = 12;
  std::vector<Affine3<double>> skinning =
      rigid ? RandomRigidSkinning(rng, num_joints) : RandomSkinning(rng, num_joints);
  if (coherent) skinning = CoherentRotations(rng, skinning);
  SkinningPalette<T> palette(num_joints);
  ASSERT_TRUE(palette.Update(skinning).ok());
  ASSERT_EQ(palette.identity_stretch(), rigid);
  ASSERT_EQ(palette.one_hemisphere(), coherent);
  ASSERT_EQ(palette.direct_rigid_blend(), coherent);
  // Eleven blocks of 32, the last partial: past the kernels' prefetch distance (4 blocks ahead).
  const int num_vertices = 333;
  for (int k = 1; k <= kMaxJobInfluences; ++k) {
    Mesh mesh = RandomMesh(rng, num_vertices, k, num_joints);
    ZeroSomeWeightRows(&mesh);
    ShrinkSomeWeightRows(&mesh);
    for (SkinningMethod method : kAllMethods) {
      const Reference ref = ReferenceSkin(method, skinning, mesh);
      for (Layout layout : {Layout::kPacked, Layout::kInterleaved, Layout::kPlanar}) {
        for (bool normals : {false, true}) {
          for (SkinningIsa isa : SupportedIsas()) {
            for (bool packed_influences : {false, true}) {
              ASSERT_TRUE(internal::SetIsaOverride(isa));
              Buffers<T> b = MakeBuffers<T>(mesh, layout);
              const SkinningJob<T> job = MakeJob(method, palette, mesh, b, normals, packed_influences);
              ASSERT_TRUE(job.Run().ok()) << job.Validate().ToString();
              double worst_p = 0, worst_n = 0;
              for (int v = 0; v < num_vertices; ++v) {
                worst_p = std::max(worst_p, (Read(job.out_positions, v) - ref.positions[v]).norm());
                if (normals) worst_n = std::max(worst_n, (Read(job.out_normals, v) - ref.normals[v]).norm());
              }
              const char* influences = packed_influences ? " packed influences" : " strided influences";
              EXPECT_LT(worst_p, Tolerance<T>()) << SkinningMethodName(method) << " k=" << k << " "
                                                 << LayoutName(layout) << " " << internal::SkinningIsaName(isa)
                                                 << influences;
              EXPECT_LT(worst_n, 5 * Tolerance<T>()) << SkinningMethodName(method) << " k=" << k << " "
                                                     << LayoutName(layout) << " " << internal::SkinningIsaName(isa)
                                                     << influences;
              if (!normals) {  // positions only: the normal stream is left alone
                EXPECT_EQ(Read(b.onrm, 0), Vector3d(-7, -7, -7));
              }
            }
          }
        }
      }
    }
  }
}

TEST(SkinningJobResult, FloatMatchesTemplatesOnEveryPath) { ExpectKernelMatchesTemplates<float>(false); }
TEST(SkinningJobResult, DoubleMatchesTemplatesOnEveryPath) { ExpectKernelMatchesTemplates<double>(false); }
TEST(SkinningJobResult, FloatRigidPaletteMatchesTemplatesOnEveryPath) { ExpectKernelMatchesTemplates<float>(true); }
TEST(SkinningJobResult, DoubleRigidPaletteMatchesTemplatesOnEveryPath) { ExpectKernelMatchesTemplates<double>(true); }
TEST(SkinningJobResult, FloatOneHemisphereMatchesTemplatesOnEveryPath) { ExpectKernelMatchesTemplates<float>(false, true); }
TEST(SkinningJobResult, FloatOneHemisphereRigidPaletteMatchesTemplatesOnEveryPath) {
  ExpectKernelMatchesTemplates<float>(true, true);
}

// identity_stretch(): set by an Update() with kAll whose every stretch is (within a few ulp) the identity,
// cleared by any scaled joint, by kLinear and by a failed Update(); carried by copies and moves.
TEST(SkinningJobResult, PaletteDetectsIdentityStretch) {
  std::mt19937 rng(11);
  const int num_joints = 7;
  std::vector<Affine3<double>> skinning = RandomRigidSkinning(rng, num_joints);
  SkinningPaletteF palette(num_joints);
  ASSERT_TRUE(palette.Update(skinning).ok());
  EXPECT_TRUE(palette.identity_stretch());
  for (int j = 0; j < num_joints; ++j) {  // rounding of the split snapped to exactly I
    const float* s = palette.rigid_data() + j * SkinningPaletteF::kRigidEntry;
    for (int c = 0; c < 9; ++c) {
      EXPECT_EQ(s[SkinningPaletteF::kRigidStretchOffset + c], c % 4 == 0 ? 1.0f : 0.0f) << "joint " << j << " entry " << c;
    }
    for (int c = 0; c < 8; ++c) {  // the symmetric form: s00 s01 s02 s11 s12 s22, 2 zeros
      EXPECT_EQ(s[c], c == 0 || c == 3 || c == 5 ? 1.0f : 0.0f) << "joint " << j << " entry " << c;
    }
  }
  SkinningPaletteF copy = palette;
  EXPECT_TRUE(copy.identity_stretch());
  SkinningPaletteF moved = std::move(copy);
  EXPECT_TRUE(moved.identity_stretch());
  EXPECT_FALSE(copy.identity_stretch());  // NOLINT(bugprone-use-after-move): moved-from is empty
  SkinningPaletteD palette_d(num_joints);
  ASSERT_TRUE(palette_d.Update(skinning).ok());
  EXPECT_TRUE(palette_d.identity_stretch());
  ASSERT_TRUE(palette.Update(skinning, PaletteContents::kLinear).ok());
  EXPECT_FALSE(palette.identity_stretch());
  Transform<double> scaled = testing::RandomRigid(rng);
  scaled.scale = Vector3d(1, 1, 1.001);
  skinning[3] = scaled.ToAffine();
  ASSERT_TRUE(palette.Update(skinning).ok());
  EXPECT_FALSE(palette.identity_stretch());
  skinning[3] = Affine3<double>::Identity();
  ASSERT_TRUE(palette.Update(skinning).ok());
  EXPECT_TRUE(palette.identity_stretch());
  EXPECT_FALSE(palette.Update(std::vector<Affine3<double>>(num_joints - 1)).ok());
  EXPECT_FALSE(palette.identity_stretch());
}

// The identity-stretch fast path gives the values the full stretch blend gives. Two palettes with the same
// rigid joints, the second with one extra scaled joint that no vertex uses (so it takes the full path):
// equal positions (== : up to the sign of zero) on every path, also with weights that do not sum to one
// (the blended stretch is then (Σ w_i) I) and with all-zero weights; equal normals for LBS and blend,
// and for DQS / CoR (A n renormalised on the fast path, A's cofactor on the full one) within 4 float ulp
// of 1 (the same direction up to rounding, the sign included where Σ w_i < 0).
TEST(SkinningJobResult, IdentityStretchFastPathEqualsFullBlend) {
  IsaGuard guard;
  std::mt19937 rng(5);
  const int num_joints = 9;
  std::vector<Affine3<double>> skinning = RandomRigidSkinning(rng, num_joints);
  SkinningPaletteF rigid(num_joints), full(num_joints + 1);
  ASSERT_TRUE(rigid.Update(skinning).ok());
  Transform<double> scaled = testing::RandomLocal(rng, true);
  skinning.push_back(scaled.ToAffine());
  ASSERT_TRUE(full.Update(skinning).ok());
  ASSERT_TRUE(rigid.identity_stretch());
  ASSERT_FALSE(full.identity_stretch());
  for (int k : {1, 3, 4, 8}) {
    Mesh mesh = RandomMesh(rng, 70, k, num_joints);
    for (int v = 0; v < mesh.num_vertices; ++v) {
      for (int i = 0; i < k; ++i) {
        float& w = mesh.weights[v * Mesh::kStride + i];
        w = v % 5 == 0 ? 0.0f : v % 5 == 1 ? 1.7f * w : w;  // all zero, scaled up, as given
      }
    }
    for (SkinningMethod method : kAllMethods) {
      for (SkinningIsa isa : SupportedIsas()) {
        ASSERT_TRUE(internal::SetIsaOverride(isa));
        Buffers<float> a = MakeBuffers<float>(mesh, Layout::kPacked), b = MakeBuffers<float>(mesh, Layout::kPacked);
        ASSERT_TRUE(MakeJob(method, rigid, mesh, a, true).Run().ok());
        ASSERT_TRUE(MakeJob(method, full, mesh, b, true).Run().ok());
        for (int v = 0; v < mesh.num_vertices; ++v) {
          EXPECT_EQ(Read(a.opos, v), Read(b.opos, v)) << SkinningMethodName(method) << " k=" << k << " v=" << v
                                                      << " " << internal::SkinningIsaName(isa);
          if (method == SkinningMethod::kDqs || method == SkinningMethod::kCor) {
            EXPECT_LE((Read(a.onrm, v) - Read(b.onrm, v)).cwiseAbs().maxCoeff(), 4.8e-7)
                << SkinningMethodName(method) << " k=" << k << " v=" << v << " " << internal::SkinningIsaName(isa);
          } else {
            EXPECT_EQ(Read(a.onrm, v), Read(b.onrm, v)) << SkinningMethodName(method) << " k=" << k << " v=" << v
                                                        << " " << internal::SkinningIsaName(isa);
          }
        }
      }
    }
  }
}

// Three rotations that no choice of signs puts in one hemisphere: the identity and 160° either way about
// x (each at 80° from the identity as quaternions, 160° from each other).
const std::vector<Affine3<double>>& TurnedApart() {
  static const std::vector<Affine3<double>> m = [] {
    std::vector<Affine3<double>> out(3, Affine3<double>::Identity());
    out[1].linear() = Eigen::AngleAxisd(160 * testing::kPi / 180, Vector3d::UnitX()).toRotationMatrix();
    out[2].linear() = Eigen::AngleAxisd(-160 * testing::kPi / 180, Vector3d::UnitX()).toRotationMatrix();
    out[1].translation() = Vector3d(0.3, -0.2, 0.5);
    return out;
  }();
  return m;
}

// one_hemisphere(): set where every two joints' rotations lie within 90° of each other as quaternions,
// whichever sign the split gives each (the palette aligns them with joint 0's); cleared by three joints
// that no signs reconcile, by kLinear and by a failed Update(); carried by copies and moves. Also for
// palettes past kHemisphereExactJoints (the sufficient test). direct_rigid_blend() with it, unless a
// joint's matrix is singular.
TEST(SkinningJobResult, PaletteDetectsOneHemisphere) {
  std::mt19937 rng(3);
  for (int num_joints : {1, 9, SkinningPaletteF::kHemisphereExactJoints + 44}) {
    std::vector<Affine3<double>> skinning = CoherentRotations(rng, RandomSkinning(rng, num_joints));
    SkinningPaletteF palette(num_joints);
    ASSERT_TRUE(palette.Update(skinning).ok());
    EXPECT_TRUE(palette.one_hemisphere()) << num_joints << " joints";
    EXPECT_TRUE(palette.direct_rigid_blend()) << num_joints << " joints";
    for (int j = 0; j < num_joints; ++j) {  // signs aligned with joint 0's; the linear entry carries q too
      const float* q0 = palette.rigid_data() + SkinningPaletteF::kRigidRealOffset;
      const float* q = q0 + j * SkinningPaletteF::kRigidEntry;
      EXPECT_GT(q[0] * q0[0] + q[1] * q0[1] + q[2] * q0[2] + q[3] * q0[3], 0.0f) << "joint " << j;
      const float* lin = palette.linear_data() + j * SkinningPaletteF::kLinearEntry;
      for (int c = 0; c < 4; ++c) EXPECT_EQ(lin[12 + c], q[c]) << "joint " << j;
    }
    SkinningPaletteF copy = palette;
    EXPECT_TRUE(copy.one_hemisphere());
    EXPECT_TRUE(copy.direct_rigid_blend());
    SkinningPaletteF moved = std::move(copy);
    EXPECT_TRUE(moved.one_hemisphere());
    EXPECT_TRUE(moved.direct_rigid_blend());
    EXPECT_FALSE(copy.one_hemisphere());  // NOLINT(bugprone-use-after-move): moved-from is empty
    EXPECT_FALSE(copy.direct_rigid_blend());  // NOLINT(bugprone-use-after-move)
    {  // A joint scaled to zero along an axis keeps S = A (not symmetric): the kernels align signs.
      const Affine3<double> kept = skinning[0];
      skinning[0].linear() = kept.linear() * Eigen::Vector3d(1, 1, 0).asDiagonal();
      ASSERT_TRUE(palette.Update(skinning).ok());
      EXPECT_FALSE(palette.direct_rigid_blend()) << num_joints << " joints";
      skinning[0] = kept;
    }
    if (num_joints >= 3) {
      const std::vector<Affine3<double>> kept = skinning;
      std::copy(TurnedApart().begin(), TurnedApart().end(), skinning.end() - 3);
      ASSERT_TRUE(palette.Update(skinning).ok());
      EXPECT_FALSE(palette.one_hemisphere()) << num_joints << " joints";
      skinning = kept;
    }
    ASSERT_TRUE(palette.Update(skinning, PaletteContents::kLinear).ok());
    EXPECT_FALSE(palette.one_hemisphere());
    for (int c = 12; c < SkinningPaletteF::kLinearEntry; ++c) EXPECT_EQ(palette.linear_data()[c], 0.0f);
    skinning[0].matrix()(0, 0) = std::numeric_limits<double>::quiet_NaN();
    EXPECT_FALSE(palette.Update(skinning).ok());
    EXPECT_FALSE(palette.one_hemisphere());
  }
}

// The float kernels' direct blend (one_hemisphere()) gives, bit for bit, what aligning signs to the pivot
// gives. Two palettes with the same joints, the second with three more that no vertex uses and no signs
// put in one hemisphere (so that it aligns signs): equal positions and normals for every method, rigid and
// scaled palettes, on every path; also with all-zero weights, weights scaled up, and cancelling pairs
// (w and -w on one joint: a degenerate blend, the pivot's parts).
TEST(SkinningJobResult, DirectRigidBlendEqualsAlignedBlend) {
  IsaGuard guard;
  std::mt19937 rng(17);
  double worst_p = 0, worst_n = 0;
  const int num_joints = 10;
  for (bool rigid : {true, false}) {
    std::vector<Affine3<double>> skinning = CoherentRotations(
        rng, rigid ? RandomRigidSkinning(rng, num_joints) : RandomSkinning(rng, num_joints));
    SkinningPaletteF direct(num_joints), aligned(num_joints + 3);
    ASSERT_TRUE(direct.Update(skinning).ok());
    skinning.insert(skinning.end(), TurnedApart().begin(), TurnedApart().end());
    ASSERT_TRUE(aligned.Update(skinning).ok());
    ASSERT_TRUE(direct.direct_rigid_blend());
    ASSERT_FALSE(aligned.one_hemisphere());
    ASSERT_FALSE(aligned.direct_rigid_blend());
    ASSERT_EQ(direct.identity_stretch(), rigid);
    ASSERT_EQ(aligned.identity_stretch(), rigid);
    for (int k : {1, 2, 3, 4, 5, 8}) {
      Mesh mesh = RandomMesh(rng, 100, k, num_joints);
      for (int v = 0; v < mesh.num_vertices; ++v) {
        for (int i = 0; i < k; ++i) {
          float& w = mesh.weights[v * Mesh::kStride + i];
          w = v % 5 == 0 ? 0.0f : v % 5 == 1 ? 1.7f * w : w;  // all zero, scaled up, as given
        }
        if (k >= 2 && v % 9 == 4) {  // a cancelling pair on one joint
          mesh.joints[v * Mesh::kStride + 1] = mesh.joints[v * Mesh::kStride];
          mesh.weights[v * Mesh::kStride + 1] = -mesh.weights[v * Mesh::kStride];
        }
      }
      for (SkinningMethod method : kAllMethods) {
        for (SkinningIsa isa : SupportedIsas()) {
          ASSERT_TRUE(internal::SetIsaOverride(isa));
          Buffers<float> a = MakeBuffers<float>(mesh, Layout::kPacked), b = MakeBuffers<float>(mesh, Layout::kPacked);
          ASSERT_TRUE(MakeJob(method, direct, mesh, a, true).Run().ok());
          ASSERT_TRUE(MakeJob(method, aligned, mesh, b, true).Run().ok());
          for (int v = 0; v < mesh.num_vertices; ++v) {
            const std::string where = std::string(SkinningMethodName(method)) + (rigid ? " rigid" : " scaled") +
                                      " k=" + std::to_string(k) + " v=" + std::to_string(v) + " " +
                                      internal::SkinningIsaName(isa);
            EXPECT_LE((Read(a.opos, v) - Read(b.opos, v)).cwiseAbs().maxCoeff(), 1e-6) << where;
            EXPECT_LE((Read(a.onrm, v) - Read(b.onrm, v)).cwiseAbs().maxCoeff(), 1e-6) << where;
            worst_p = std::max(worst_p, (Read(a.opos, v) - Read(b.opos, v)).cwiseAbs().maxCoeff());
            worst_n = std::max(worst_n, (Read(a.onrm, v) - Read(b.onrm, v)).cwiseAbs().maxCoeff());
          }
        }
      }
    }
  }
  std::printf("direct x aligned rigid blend: largest difference %.3g in positions, %.3g in normals\n", worst_p, worst_n);
}

TEST(SkinningJobResult, ReportsThePathsItRuns) {
  IsaGuard guard;
  EXPECT_TRUE(internal::IsaSupported(SkinningIsa::kBaseline));
  for (SkinningIsa isa : kAllIsas) {
    EXPECT_EQ(internal::SetIsaOverride(isa), internal::IsaSupported(isa)) << internal::SkinningIsaName(isa);
    if (internal::IsaSupported(isa)) {
      EXPECT_EQ(internal::ActiveIsa(), isa);
    }
    std::printf("skinning path %s: %s\n", internal::SkinningIsaName(isa),
                internal::IsaSupported(isa) ? "tested" : "not supported by this CPU or build, skipped");
  }
}

// Identity skinning matrices leave the mesh as it is, for every method.
TEST(SkinningJobResult, IdentityPaletteGivesRestMesh) {
  std::mt19937 rng(7);
  const int num_joints = 6;
  std::vector<Affine3<double>> identity(num_joints, Affine3<double>::Identity());
  SkinningPaletteF palette(num_joints);
  ASSERT_TRUE(palette.Update(identity).ok());
  const Mesh mesh = RandomMesh(rng, 50, 4, num_joints);
  for (SkinningMethod method : kAllMethods) {
    Buffers<float> b = MakeBuffers<float>(mesh, Layout::kPacked);
    ASSERT_TRUE(MakeJob(method, palette, mesh, b, true).Run().ok());
    for (int v = 0; v < mesh.num_vertices; ++v) {
      EXPECT_LT((Read(b.opos, v) - Vector3d(&mesh.positions[3 * v])).norm(), 1e-6) << SkinningMethodName(method);
      EXPECT_LT((Read(b.onrm, v) - Vector3d(&mesh.normals[3 * v])).norm(), 1e-6) << SkinningMethodName(method);
    }
  }
}

// Output streams equal to their input streams: the same result as out of place.
TEST(SkinningJobResult, InPlaceEqualsOutOfPlace) {
  std::mt19937 rng(11);
  const std::vector<Affine3<double>> skinning = RandomSkinning(rng, 8);
  SkinningPaletteF palette(8);
  ASSERT_TRUE(palette.Update(skinning).ok());
  const Mesh mesh = RandomMesh(rng, 100, 3, 8);
  for (SkinningMethod method : kAllMethods) {
    Buffers<float> a = MakeBuffers<float>(mesh, Layout::kInterleaved);
    ASSERT_TRUE(MakeJob(method, palette, mesh, a, true).Run().ok());
    Buffers<float> b = MakeBuffers<float>(mesh, Layout::kInterleaved);
    SkinningJobF in_place = MakeJob(method, palette, mesh, b, true);
    in_place.out_positions = {const_cast<float*>(b.pos.data), b.pos.size, b.pos.stride, b.pos.component_stride};
    in_place.out_normals = {const_cast<float*>(b.nrm.data), b.nrm.size, b.nrm.stride, b.nrm.component_stride};
    ASSERT_TRUE(in_place.Run().ok());
    for (int v = 0; v < mesh.num_vertices; ++v) {
      EXPECT_EQ(Read(a.opos, v), Read(b.pos, v)) << SkinningMethodName(method);
      EXPECT_EQ(Read(a.onrm, v), Read(b.nrm, v)) << SkinningMethodName(method);
    }
  }
}

// A sub-range writes only its own vertices.
TEST(SkinningJobResult, RangeWritesOnlyItsVertices) {
  std::mt19937 rng(3);
  const std::vector<Affine3<double>> skinning = RandomSkinning(rng, 8);
  SkinningPaletteF palette(8);
  ASSERT_TRUE(palette.Update(skinning, PaletteContents::kLinear).ok());
  const Mesh mesh = RandomMesh(rng, 100, 2, 8);
  Buffers<float> b = MakeBuffers<float>(mesh, Layout::kPacked);
  SkinningJobF job = MakeJob(SkinningMethod::kLbs, palette, mesh, b, false);
  job.begin = 13;
  job.end = 71;
  ASSERT_TRUE(job.Run().ok());
  const Reference ref = ReferenceSkin(SkinningMethod::kLbs, skinning, mesh);
  for (int v = 0; v < mesh.num_vertices; ++v) {
    if (v >= 13 && v < 71) {
      EXPECT_LT((Read(b.opos, v) - ref.positions[v]).norm(), 2e-5);
    } else {
      EXPECT_EQ(Read(b.opos, v), Vector3d(-7, -7, -7)) << v;
    }
  }
}

// An index past the palette reads the palette's zero entry: it adds nothing and reads no memory out of
// bounds; ValidateJointIndices reports it.
TEST(SkinningJobResult, IndexPastPaletteAddsNothing) {
  SkinningPaletteF palette(2);
  std::vector<Affine3<double>> m(2, Affine3<double>::Identity());
  m[1].translation() = Vector3d(1, 2, 3);
  ASSERT_TRUE(palette.Update(m).ok());
  const float pos[3] = {1, 1, 1};
  float out[3] = {};
  const uint16_t idx[2] = {1, 999};
  const float w[2] = {0.5f, 0.5f};
  SkinningJobF job;
  job.influences = 2;
  job.palette = &palette;
  job.end = 1;
  job.in_positions = Vec3Stream<const float>::Packed(pos, 1);
  job.out_positions = Vec3Stream<float>::Packed(out, 1);
  job.joint_indices = {idx, 1, 2 * sizeof(uint16_t)};
  job.joint_weights = {w, 1, 2 * sizeof(float)};
  ASSERT_TRUE(job.Run().ok());
  EXPECT_FLOAT_EQ(out[0], 1.0f);  // 0.5 * (1 + 1) + nothing
  EXPECT_FLOAT_EQ(out[1], 1.5f);
  EXPECT_FLOAT_EQ(out[2], 2.0f);
  const Status s = ValidateJointIndices(job);
  EXPECT_EQ(s.code(), StatusCode::kOutOfRange);
  EXPECT_NE(s.message().find("999"), std::string::npos) << s.message();
  for (SkinningMethod method : {SkinningMethod::kDqs, SkinningMethod::kCor, SkinningMethod::kBlend}) {
    job.method = method;
    job.cor_centres = job.in_positions;
    job.blend_factors = {w, 1, sizeof(float)};
    EXPECT_TRUE(job.Run().ok());
  }
}

TEST(SkinningJobResult, RunParallelIsBitwiseEqualToRun) {
  std::mt19937 rng(5);
  const std::vector<Affine3<double>> skinning = RandomSkinning(rng, 10);
  SkinningPaletteF palette(10);
  ASSERT_TRUE(palette.Update(skinning).ok());
  const Mesh mesh = RandomMesh(rng, 1001, 4, 10);
  ThreadPool pool(3);
  for (SkinningMethod method : kAllMethods) {
    Buffers<float> single = MakeBuffers<float>(mesh, Layout::kPacked);
    ASSERT_TRUE(MakeJob(method, palette, mesh, single, true).Run().ok());
    for (int threads = 1; threads <= 5; ++threads) {
      Buffers<float> par = MakeBuffers<float>(mesh, Layout::kPacked);
      ASSERT_TRUE(RunParallel(MakeJob(method, palette, mesh, par, true), &pool, threads).ok());
      EXPECT_EQ(std::memcmp(single.out.data(), par.out.data(), single.out.size() * sizeof(float)), 0)
          << SkinningMethodName(method) << " threads=" << threads;
    }
  }
  // A job with an odd range, double precision.
  SkinningPaletteD paletted(10);
  ASSERT_TRUE(paletted.Update(skinning).ok());
  Buffers<double> single = MakeBuffers<double>(mesh, Layout::kPlanar);
  SkinningJobD job = MakeJob(SkinningMethod::kDqs, paletted, mesh, single, true);
  job.begin = 17;
  job.end = 999;
  ASSERT_TRUE(job.Run().ok());
  Buffers<double> par = MakeBuffers<double>(mesh, Layout::kPlanar);
  SkinningJobD pjob = MakeJob(SkinningMethod::kDqs, paletted, mesh, par, true);
  pjob.begin = 17;
  pjob.end = 999;
  ASSERT_TRUE(RunParallel(pjob, &pool, 3).ok());
  EXPECT_EQ(std::memcmp(single.out.data(), par.out.data(), single.out.size() * sizeof(double)), 0);
}

// A runner that runs the tasks serially, last first, and records how many it was given.
class ReverseRunner final : public ParallelRunner {
 public:
  explicit ReverseRunner(int threads) : threads_(threads) {}
  int num_threads() const override { return threads_; }
  void ParallelFor(int num_tasks, TaskRef task) override {
    calls.push_back(num_tasks);
    for (int i = num_tasks - 1; i >= 0; --i) task(i);
  }
  std::vector<int> calls;

 private:
  int threads_;
};

TEST(SkinningJobResult, RunParallelSplitsIntoRangesThatRunInAnyOrder) {
  std::mt19937 rng(8);
  const std::vector<Affine3<double>> skinning = RandomSkinning(rng, 10);
  SkinningPaletteF palette(10);
  ASSERT_TRUE(palette.Update(skinning).ok());
  // 20000 vertices: 625 blocks, enough for 4 ranges per thread of >= 64 blocks; 1001: 32 blocks, one
  // range per thread; 40: two blocks, so never more than two ranges.
  for (const auto& [vertices, threads, expected_tasks] :
       {std::tuple{20000, 2, 8}, std::tuple{20000, 3, 9}, std::tuple{1001, 2, 2}, std::tuple{40, 5, 2}}) {
    const Mesh mesh = RandomMesh(rng, vertices, 4, 10);
    for (SkinningMethod method : kAllMethods) {
      Buffers<float> single = MakeBuffers<float>(mesh, Layout::kPacked);
      ASSERT_TRUE(MakeJob(method, palette, mesh, single, true).Run().ok());
      Buffers<float> par = MakeBuffers<float>(mesh, Layout::kPacked);
      ReverseRunner runner(threads);
      ASSERT_TRUE(RunParallel(MakeJob(method, palette, mesh, par, true), &runner, threads).ok());
      ASSERT_EQ(runner.calls.size(), 1u);
      EXPECT_EQ(runner.calls[0], expected_tasks) << vertices << " vertices, " << threads << " threads";
      EXPECT_EQ(std::memcmp(single.out.data(), par.out.data(), single.out.size() * sizeof(float)), 0)
          << SkinningMethodName(method) << " " << vertices << " vertices, " << threads << " threads";
    }
  }
}

TEST(SkinningJobResult, ThreadPoolRunsEveryTaskOnce) {
  ThreadPool pool(4);
  EXPECT_EQ(pool.num_threads(), 4);
  for (int round = 0; round < 200; ++round) {
    std::vector<std::atomic<int>> hits(1 + round % 13);
    pool.ParallelFor(static_cast<int>(hits.size()), [&](int i) { hits[i].fetch_add(1); });
    for (auto& h : hits) ASSERT_EQ(h.load(), 1);
  }
  // Calls back to back (workers still spinning), after pauses past the spin (workers asleep), and with
  // no spin at all; tasks of uneven length, so that the caller waits for workers on some calls.
  for (std::chrono::microseconds spin : {std::chrono::microseconds(0), std::chrono::microseconds(200)}) {
    ThreadPool p(3, spin);
    for (int round = 0; round < 120; ++round) {
      if (round % 3 == 2) std::this_thread::sleep_for(std::chrono::microseconds(400));
      std::vector<std::atomic<int>> hits(1 + round % 7);
      p.ParallelFor(static_cast<int>(hits.size()), [&](int i) {
        if (i == round % 4) std::this_thread::sleep_for(std::chrono::microseconds(50));
        hits[i].fetch_add(1);
      });
      for (auto& h : hits) ASSERT_EQ(h.load(), 1) << "spin " << spin.count() << " us, round " << round;
    }
  }
  ThreadPool one(1);
  int sum = 0;
  one.ParallelFor(10, [&](int i) { sum += i; });
  EXPECT_EQ(sum, 45);
}

TEST(SkinningJobResult, PartitionGroupsByInfluenceCount) {
  SkinWeights w = SkinWeights::Zeros(6, 4);
  const float rows[6][4] = {{1, 0, 0, 0}, {0.5f, 0, 0.5f, 0}, {0.25f, 0.25f, 0.25f, 0.25f},
                            {0, 0, 0, 1},  {0, 0, 0, 0},       {0.2f, 0.3f, 0.5f, 0}};
  for (int v = 0; v < 6; ++v) {
    for (int i = 0; i < 4; ++i) {
      w.weight(v, i) = rows[v][i];
      w.joint(v, i) = static_cast<uint16_t>(10 * v + i);
    }
  }
  Result<InfluencePartition> p = PartitionByInfluenceCount(w);
  ASSERT_TRUE(p.ok()) << p.status().ToString();
  EXPECT_EQ(p->order, (std::vector<uint32_t>{4, 0, 3, 1, 5, 2}));
  EXPECT_EQ(p->ranges[0].begin, 0u);
  EXPECT_EQ(p->ranges[0].end, 1u);
  EXPECT_EQ(p->ranges[1].end, 3u);
  EXPECT_EQ(p->ranges[2].end, 4u);
  EXPECT_EQ(p->ranges[3].end, 5u);
  EXPECT_EQ(p->ranges[4].end, 6u);
  EXPECT_EQ(p->ranges[5].begin, 6u);
  // Row 2 of the partitioned weights is vertex 3: its one influence moved to the first slot.
  EXPECT_EQ(p->weights.joint(2, 0), 33);
  EXPECT_EQ(p->weights.weight(2, 0), 1.0f);
  EXPECT_EQ(p->weights.weight(2, 1), 0.0f);
  // Row 3 is vertex 1: slots 0 and 2.
  EXPECT_EQ(p->weights.joint(3, 1), 12);

  SkinWeights nine = SkinWeights::Zeros(1, 9);
  for (int i = 0; i < 9; ++i) nine.weight(0, i) = 1.0f / 9;
  EXPECT_FALSE(PartitionByInfluenceCount(nine).ok());
}

// ---- Validity ------------------------------------------------------------------------------------------

struct ValidFixture {
  SkinningPaletteF palette{3};
  SkinningPaletteF linear_only{3};
  float pos[4 * 3] = {};
  float nrm[4 * 3] = {};
  float out[4 * 3] = {};
  float onrm[4 * 3] = {};
  uint16_t idx[4 * 2] = {};
  float w[4 * 2] = {};
  float alpha[4] = {};

  ValidFixture() {
    std::vector<Affine3<double>> m(3, Affine3<double>::Identity());
    (void)palette.Update(m);
    (void)linear_only.Update(m, PaletteContents::kLinear);
  }
  SkinningJobF Job() {
    SkinningJobF job;
    job.influences = 2;
    job.palette = &palette;
    job.end = 4;
    job.in_positions = Vec3Stream<const float>::Packed(pos, 4);
    job.out_positions = Vec3Stream<float>::Packed(out, 4);
    job.joint_indices = {idx, 4, 2 * sizeof(uint16_t)};
    job.joint_weights = {w, 4, 2 * sizeof(float)};
    return job;
  }
};

void ExpectInvalid(const SkinningJobF& job, const std::string& needle) {
  const Status s = job.Validate();
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument) << needle;
  EXPECT_NE(s.message().find(needle), std::string::npos) << "'" << s.message() << "' lacks '" << needle << "'";
  EXPECT_FALSE(job.Run().ok());
}

TEST(SkinningJobValidity, AcceptsAValidJob) {
  ValidFixture f;
  EXPECT_TRUE(f.Job().Validate().ok());
  SkinningJobF empty = f.Job();
  empty.begin = empty.end = 2;
  EXPECT_TRUE(empty.Run().ok());
}

TEST(SkinningJobValidity, RejectsInfluenceCount) {
  ValidFixture f;
  SkinningJobF job = f.Job();
  job.influences = 0;
  ExpectInvalid(job, "influences");
  job.influences = 9;
  ExpectInvalid(job, "influences");
}

TEST(SkinningJobValidity, RejectsPalette) {
  ValidFixture f;
  SkinningJobF job = f.Job();
  job.palette = nullptr;
  ExpectInvalid(job, "palette is null");
  SkinningPaletteF never_updated(3);
  job.palette = &never_updated;
  ExpectInvalid(job, "not ready");
  job.palette = &f.linear_only;
  EXPECT_TRUE(job.Validate().ok());  // LBS needs only the matrices
  job.method = SkinningMethod::kDqs;
  ExpectInvalid(job, "PaletteContents::kAll");
  // A failed Update leaves the palette unusable.
  SkinningPaletteF bad(3);
  std::vector<Affine3<double>> two(2, Affine3<double>::Identity());
  EXPECT_FALSE(bad.Update(two).ok());
  std::vector<Affine3<double>> nan(3, Affine3<double>::Identity());
  nan[1](0, 0) = std::nan("");
  EXPECT_FALSE(bad.Update(nan).ok());
  EXPECT_FALSE(bad.ready());
  // Copies carry the contents; a moved-from palette is empty and not ready.
  SkinningPaletteF copy = f.palette;
  EXPECT_TRUE(copy.ready());
  EXPECT_EQ(std::memcmp(copy.linear_data(), f.palette.linear_data(), 4 * 16 * sizeof(float)), 0);
  SkinningPaletteF moved = std::move(copy);
  EXPECT_TRUE(moved.ready());
  EXPECT_FALSE(copy.ready());  // NOLINT(bugprone-use-after-move): checking the moved-from state
  EXPECT_EQ(copy.num_joints(), 0);
  job.palette = &copy;
  ExpectInvalid(job, "not ready");
}

TEST(SkinningJobValidity, RejectsNullAndMissingStreams) {
  ValidFixture f;
  SkinningJobF job = f.Job();
  job.in_positions.data = nullptr;
  ExpectInvalid(job, "in_positions is null");
  job = f.Job();
  job.out_positions.data = nullptr;
  ExpectInvalid(job, "out_positions is null");
  job = f.Job();
  job.joint_indices.data = nullptr;
  ExpectInvalid(job, "joint_indices is null");
  job = f.Job();
  job.joint_weights.data = nullptr;
  ExpectInvalid(job, "joint_weights is null");
  job = f.Job();
  job.in_normals = Vec3Stream<const float>::Packed(f.nrm, 4);
  ExpectInvalid(job, "without out_normals");
  job = f.Job();
  job.out_normals = Vec3Stream<float>::Packed(f.onrm, 4);
  ExpectInvalid(job, "without in_normals");
  job = f.Job();
  job.method = SkinningMethod::kCor;
  ExpectInvalid(job, "cor_centres is null");
  job.method = SkinningMethod::kBlend;
  ExpectInvalid(job, "blend_factors is null");
}

TEST(SkinningJobValidity, RejectsShortStreamsAndBadRange) {
  ValidFixture f;
  SkinningJobF job = f.Job();
  job.begin = 3;
  job.end = 2;
  ExpectInvalid(job, "begin 3 is after end 2");
  job = f.Job();
  job.in_positions.size = 3;
  ExpectInvalid(job, "in_positions holds 3 vertices");
  job = f.Job();
  job.out_positions.size = 3;
  ExpectInvalid(job, "out_positions holds 3");
  job = f.Job();
  job.joint_indices.size = 2;
  ExpectInvalid(job, "joint_indices holds 2");
  job = f.Job();
  job.joint_weights.size = 1;
  ExpectInvalid(job, "joint_weights holds 1");
  job = f.Job();
  job.in_normals = Vec3Stream<const float>::Packed(f.nrm, 3);
  job.out_normals = Vec3Stream<float>::Packed(f.onrm, 4);
  ExpectInvalid(job, "in_normals holds 3");
  job = f.Job();
  job.method = SkinningMethod::kCor;
  job.cor_centres = Vec3Stream<const float>::Packed(f.pos, 2);
  ExpectInvalid(job, "cor_centres holds 2");
  job = f.Job();
  job.method = SkinningMethod::kBlend;
  job.blend_factors = {f.alpha, 3, sizeof(float)};
  ExpectInvalid(job, "blend_factors holds 3");
}

TEST(SkinningJobValidity, RejectsBadStrides) {
  ValidFixture f;
  SkinningJobF job = f.Job();
  job.in_positions.stride = 0;
  ExpectInvalid(job, "in_positions: stride 0");
  job = f.Job();
  job.in_positions.stride = 13;
  ExpectInvalid(job, "in_positions: stride 13");
  job = f.Job();
  job.in_positions.component_stride = 2;
  ExpectInvalid(job, "in_positions: component stride 2");
  job = f.Job();
  job.out_positions.stride = 8;  // vertex v's z would be vertex v+1's y
  ExpectInvalid(job, "make vertices overlap");
  job = f.Job();
  job.joint_indices.stride = 2;  // one index per vertex for k = 2
  ExpectInvalid(job, "joint_indices: stride 2 bytes is less than 2 values");
  job = f.Job();
  job.joint_indices.stride = 3;
  ExpectInvalid(job, "joint_indices: stride 3 is not");
  job = f.Job();
  job.joint_weights.stride = 6;
  ExpectInvalid(job, "joint_weights: stride 6");
  job = f.Job();
  job.in_positions.data = reinterpret_cast<const float*>(reinterpret_cast<const char*>(f.pos) + 1);
  ExpectInvalid(job, "not aligned");
  // Planar outputs are fine: component stride covers all vertices.
  job = f.Job();
  job.out_positions = Vec3Stream<float>::Planar(f.out, 4);
  EXPECT_TRUE(job.Validate().ok());
}

TEST(SkinningJobValidity, RunParallelRejectsThreadCountAndInvalidJobs) {
  ValidFixture f;
  ThreadPool pool(2);
  EXPECT_FALSE(RunParallel(f.Job(), &pool, 0).ok());
  SkinningJobF job = f.Job();
  job.influences = 0;
  EXPECT_EQ(RunParallel(job, &pool, 2).code(), StatusCode::kInvalidArgument);
  EXPECT_TRUE(RunParallel(f.Job(), nullptr, 4).ok());
}

}  // namespace
}  // namespace rigsolve
