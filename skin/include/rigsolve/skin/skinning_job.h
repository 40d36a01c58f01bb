// SkinningJob: the runtime batch skinning kernels (LBS, DQS, centres of rotation, LBS/DQS blend) over
// strided vertex streams, float or double, single- or multi-threaded, allocating nothing per call.
//
//   // Once per character: a palette sized for its joints (the only allocation).
//   SkinningPaletteF palette(skeleton.num_joints());
//   // Once per frame: skinning matrices (model × inverse bind), then the palette from them.
//   LocalToModel<float>(skeleton, pose_local, model);
//   SkinningMatrices<float>(skeleton, model, skinning);
//   RIGSOLVE_RETURN_IF_ERROR(palette.Update(skinning));          // 3x4 matrices + rigid/stretch split
//   // Per mesh (or per influence-count partition of it):
//   SkinningJobF job;
//   job.method = SkinningMethod::kDqs;
//   job.influences = 4;
//   job.palette = &palette;
//   job.begin = 0; job.end = num_vertices;
//   job.in_positions = Vec3Stream<const float>::Packed(rest_xyz, num_vertices);   // V x 3, AoS
//   job.joint_indices = {skin.joints.data(), num_vertices, 4 * sizeof(uint16_t)};  // V x k
//   job.joint_weights = {skin.weights.data(), num_vertices, 4 * sizeof(float)};    // V x k
//   job.out_positions = Vec3Stream<float>::Packed(posed_xyz, num_vertices);
//   RIGSOLVE_RETURN_IF_ERROR(job.Run());
//   // Or over a pool made once (std::thread workers, no OpenMP):
//   ThreadPool pool(2);
//   RIGSOLVE_RETURN_IF_ERROR(RunParallel(job, &pool, 2));
//
// Spaces. Input positions, normals and CoR centres are in model space at bind time (glTF: the mesh's
// POSITION and NORMAL, which the inverse bind matrices map from); outputs are in posed model space. The
// palette holds, per joint j, the skinning matrix M_j = model_j × inverse_bind_j (bind-time model space
// to posed model space) as a 3x4 matrix, and for DQS / CoR / blend its split M_j = [R_j S_j | t_j] into a
// unit dual quaternion (R_j, t_j) and a symmetric stretch S_j (see rigid_stretch.h).
//
// The maths per vertex v with influences (j_i, w_i), i < k — identical to the per-vertex templates in
// vertex_transform.h, dqs.h and cor.h, which the tests pin these kernels to at float precision. Every
// method yields an affine map v' = A_v v + b_v; normals map through the cofactor of A_v, renormalised
// (unchanged when that is degenerate):
//   kLbs:   A|b = Σ w_i M_{j_i}.
//   kDqs:   dual quaternions sign-aligned to the largest-weight influence, blended, normalised by the
//           real part's norm: A = R(q) S_blend, b = t(q), S_blend = Σ w_i S_{j_i}.
//   kCor:   per-vertex centre p* (Le & Hodgins 2016): q = normalised sign-aligned quaternion blend,
//           v' = R(q) S_blend (v − p*) + (Σ w_i M_{j_i}) p*.
//   kBlend: per-vertex factor α in [0, 1]: A|b = (1 − α) A|b_lbs + α A|b_dqs (Maya's weight-blended).
// Weights are used as given (no implied last weight); normalise them first if they must sum to one.
//
// Streams. Each stream is a base pointer, a vertex count, and byte strides, so that interleaved (AoS,
// e.g. a 32-byte vertex with position then normal) and planar (SoA: separate x[], y[], z[] arrays, or
// separate position and normal arrays) buffers both work without copies:
//   component c of vertex v is at  (char*)data + v * stride + c * component_stride.
// Joint indices (uint16) and weights (float) of vertex v are k consecutive values at
// (char*)data + v * stride. Streams are addressed by absolute vertex index: [begin, end) selects the
// vertices, so callers can split a mesh into ranges (RunParallel does) without offsetting pointers.
//
// In place. An output stream may be exactly its input stream (same data pointer and strides): each vertex
// is read before it is written. Any other overlap between outputs and inputs, or between the two
// outputs, is undefined (not checked).
//
// Joint indices are not scanned by Validate() (that would read every index twice per call): an index
// ≥ the palette's joint count reads an extra all-zero palette entry and never reads out of bounds. With
// a zero weight (an unused slot, which SkinWeights allows) it is exactly what the templates do: the slot
// adds nothing. With a non-zero weight (a caller's error, which the templates assert on) LBS still adds
// nothing, and DQS / CoR / blend may take that slot as the sign pivot (unspecified results).
// SkinWeights::Validate(num_joints) checks indices once at load time, and ValidateJointIndices() below
// checks a job's range on demand. Weights are not checked either: non-negative finite values expected.
//
// Threads. Run() is safe to call concurrently on jobs whose outputs are distinct (the palette and inputs
// are only read; a palette must not be Update()d while a job reads it). A ThreadPool may be shared by
// threads (its ParallelFor calls run one at a time). RunParallel() splits [begin, end) into ranges
// over a ParallelRunner; its results are bitwise identical to Run() (each vertex is computed by the
// same instructions wherever its range falls).
//
// Speed. Kernels process blocks of 32 vertices: per vertex the k palette entries are blended with
// whole-vector FMAs, then the block is transformed in structure-of-arrays loops the compiler vectorises
// across vertices (on AVX-512 and AVX2 with float, the dual quaternions and blended rows reach those loops
// through hand-written transposes). In float, DQS, CoR and blend blend each vertex's dual quaternions
// and stretch as one row where the palette's rotations need no sign alignment
// (SkinningPalette::direct_rigid_blend(); every frame of the sample animations), else they stage each
// influence's parts and align signs across the block, at a higher cost (docs/benchmarks.md). The library
// is built for baseline x86-64 and dispatches at run time to AVX2+FMA or AVX-512 code where the CPU has
// it (no -march=native needed). Packed (V x 3) and planar streams have
// vectorised load/store paths; other strides take a scalar gather, and packed V x k indices and weights
// a vectorised one. Each block prefetches the streams of the block 128 vertices ahead, the outputs for
// writing (what lets large meshes run near the memory bound). Partition a mesh by influence count
// (PartitionByInfluenceCount) and run one job per count: the cost grows with k. Figures:
// docs/benchmarks.md.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <mutex>
#include <span>
#include <thread>
#include <vector>

#include "rigsolve/rig/status.h"
#include "rigsolve/rig/types.h"
#include "rigsolve/skin/skin_mesh.h"  // SkinningMethod
#include "rigsolve/skin/skin_weights.h"

namespace rigsolve {

// The largest influence count one job handles (the inner loops are instantiated for k = 1 .. 8).
inline constexpr int kMaxJobInfluences = 8;

// A strided stream of `size` elements, each a group of values of type T starting at
// (char*)data + v * stride. T may be const.
template <typename T>
struct StridedSpan {
  T* data = nullptr;
  size_t size = 0;    // elements (vertices) addressable from data
  size_t stride = 0;  // bytes from one element to the next
};

// A stream of `size` 3-vectors: component c of vertex v at (char*)data + v * stride + c * component_stride.
template <typename T>
struct Vec3Stream {
  T* data = nullptr;
  size_t size = 0;                       // vertices addressable from data
  size_t stride = 3 * sizeof(T);         // bytes between vertices
  size_t component_stride = sizeof(T);   // bytes between x, y and z of one vertex

  // V x 3 packed rows (x y z x y z ...).
  static Vec3Stream Packed(T* xyz, size_t n) { return {xyz, n, 3 * sizeof(T), sizeof(T)}; }
  // Planar SoA: x[0..n), then y[0..n), then z[0..n) in one array of 3n values.
  static Vec3Stream Planar(T* x, size_t n) { return {x, n, sizeof(T), n * sizeof(T)}; }
  bool empty() const { return data == nullptr; }
};

// What SkinningPalette::Update() prepares.
enum class PaletteContents {
  kLinear,  // 3x4 matrices only: enough for kLbs
  kAll,     // also the rigid/stretch split: kDqs, kCor and kBlend need it
};

// Per-joint data prepared once per frame from the skinning matrices, read by every job of that frame.
// Storage is allocated by the constructor (J + 1 entries; the last is all zero, see "Joint indices"
// above); Update() allocates nothing.
template <typename T>
class SkinningPalette {
 public:
  // Values per joint entry: linear entries 16 (a 64-byte row for float), rigid entries 32.
  static constexpr int kLinearEntry = 16;
  static constexpr int kRigidEntry = 32;
  static constexpr int kRigidRealOffset = 8;      // rotation x y z w, then the dual part's x y z w
  static constexpr int kRigidStretchOffset = 16;   // S row-major

  SkinningPalette() = default;
  explicit SkinningPalette(int num_joints);
  SkinningPalette(const SkinningPalette& other);
  SkinningPalette& operator=(const SkinningPalette& other);
  SkinningPalette(SkinningPalette&& other) noexcept;  // leaves `other` empty (0 joints, not ready)
  SkinningPalette& operator=(SkinningPalette&& other) noexcept;

  // Fills the palette from J = num_joints() skinning matrices (bind-time model space to posed model
  // space), float or double; the rigid/stretch split is computed in the matrices' precision, then stored
  // as T. Fails (kInvalidArgument) when skinning.size() != num_joints() or a matrix holds NaN/Inf; on
  // failure the palette is not ready() until a successful Update().
  Status Update(std::span<const Affine3<float>> skinning, PaletteContents contents = PaletteContents::kAll);
  Status Update(std::span<const Affine3<double>> skinning, PaletteContents contents = PaletteContents::kAll);

  int num_joints() const { return num_joints_; }
  // Whether the last Update() succeeded, and with which contents.
  bool ready() const { return ready_; }
  bool has_rigid() const { return ready_ && contents_ == PaletteContents::kAll; }

  // Whether the last Update() (with kAll) found every joint's stretch S to be the identity: no joint
  // scaled or sheared, the common case. A stretch within kIdentityStretchUlps × ε of the identity (largest
  // entry of |S − I|, ε = T's machine epsilon; the split's rounding leaves rigid matrices a few ulp off)
  // is stored as exactly I. The kernels then skip the stretch blend: with S_j = I for every joint,
  // S_blend = (Σ w_i) I, so A = (Σ w_i) R(q), and positions are the values the full blend gives. Normals
  // (DQS, CoR) are then A n renormalised rather than A's cofactor applied to n: the same direction (the
  // cofactor of s R is s² R, sign-corrected by sign(s)), equal to the full blend's up to rounding.
  static constexpr int kIdentityStretchUlps = 8;
  bool identity_stretch() const { return has_rigid() && identity_stretch_; }

  // Whether the last Update() (with kAll) found every two joints' rotations within 90° of each other as
  // unit quaternions (q_a · q_b >= kHemisphereMinDot, each joint's sign chosen to agree with joint 0's;
  // as rotations, less than 180° apart): true of every frame of the four sample glTF animations
  // (tests/skin/skinning_methods_test.cc), false for rotations drawn at random. DQS's alignment of signs
  // to each vertex's pivot then changes no sign. Exact for palettes of up to kHemisphereExactJoints
  // joints; larger ones use a sufficient test (every rotation within 44.9° of their mean) that may
  // report false where the exact test would not.
  static constexpr double kHemisphereMinDot = 1e-4;
  static constexpr int kHemisphereExactJoints = 256;
  bool one_hemisphere() const { return has_rigid() && one_hemisphere_; }

  // Whether the float kernels of DQS, CoR and blend blend each vertex's dual quaternions directly,
  // weights as given, with the stretch in the same 16-value row: one_hemisphere(), and every stretch
  // symmetric to within kSymmetricStretchUlps × ε (all but singular matrices, whose split keeps S = A,
  // see rigid_stretch.h). The values are those of the aligned blend up to rounding: a few float ulp, from
  // fused multiply-adds in a different order and the symmetrised stretch. Otherwise, and for double,
  // the kernels align signs across each block.
  static constexpr int kSymmetricStretchUlps = 64;
  bool direct_rigid_blend() const { return one_hemisphere() && symmetric_stretch_; }

  // Raw entries for the kernels, (J + 1) x kLinearEntry and (J + 1) x kRigidEntry, 64-byte aligned:
  //   linear: the 3x4 matrix row-major (m00 m01 m02 t0 m10 m11 m12 t1 m20 m21 m22 t2), then the rigid
  //           split's rotation quaternion (x y z w; zeros for kLinear), which CoR blends with the 3x4.
  //   rigid:  the upper triangle of (S + Sᵀ) / 2 (s00 s01 s02 s11 s12 s22), 2 zeros, rotation
  //           quaternion (x y z w), dual part (x y z w); then S row-major (9) and 7 zeros. The first 16
  //           values blend in one 64-byte row, stretch and dual quaternion together (direct_rigid_blend();
  //           for an identity stretch the first value blends to Σ w_i); the aligned blend reads S and
  //           the parts apart. Each joint's quaternion sign agrees with joint 0's (q · q_0 >= 0).
  // (S is symmetric for det > 0 but not for singular matrices, see rigid_stretch.h: all 9 are kept;
  // within kIdentityStretchUlps × ε of the identity it is stored as exactly I, see identity_stretch().)
  const T* linear_data() const { return linear_; }
  const T* rigid_data() const { return rigid_; }

 private:
  struct Free { void operator()(T* p) const; };
  void Allocate(int num_joints);
  template <typename U>
  Status UpdateImpl(std::span<const Affine3<U>> skinning, PaletteContents contents);
  bool RotationsInOneHemisphere() const;
  int num_joints_ = 0;
  bool ready_ = false;
  PaletteContents contents_ = PaletteContents::kLinear;
  bool identity_stretch_ = false;
  bool one_hemisphere_ = false;
  bool symmetric_stretch_ = false;
  std::unique_ptr<T, Free> storage_;
  T* linear_ = nullptr;
  T* rigid_ = nullptr;
};
using SkinningPaletteF = SkinningPalette<float>;
using SkinningPaletteD = SkinningPalette<double>;

template <typename T>
struct SkinningJob {
  // Inputs.
  SkinningMethod method = SkinningMethod::kLbs;
  int influences = 0;                          // k, 1 .. kMaxJobInfluences
  const SkinningPalette<T>* palette = nullptr;
  size_t begin = 0, end = 0;                   // the vertex range [begin, end) to skin

  Vec3Stream<const T> in_positions;            // V x 3, bind-time model space
  Vec3Stream<const T> in_normals;              // V x 3 unit normals; optional (null: positions only)
  StridedSpan<const uint16_t> joint_indices;   // V x k palette indices
  StridedSpan<const float> joint_weights;      // V x k weights (non-negative)
  Vec3Stream<const T> cor_centres;             // V x 3 centres p* (model space at bind): kCor only
  StridedSpan<const float> blend_factors;      // V x 1 α: kBlend only (0 = LBS, 1 = DQS)

  // Outputs, posed model space.
  Vec3Stream<T> out_positions;                 // V x 3
  Vec3Stream<T> out_normals;                   // V x 3 unit normals; required iff in_normals is given

  // Fails with kInvalidArgument, naming the field, when:
  //  - influences is not in [1, kMaxJobInfluences];
  //  - palette is null or not ready (Update() not called or failed), or the method is kDqs, kCor or
  //    kBlend and the palette was updated with PaletteContents::kLinear;
  //  - begin > end;
  //  - in_positions, joint_indices, joint_weights or out_positions is null; exactly one of in_normals
  //    and out_normals is null; the method is kCor and cor_centres is null, or kBlend and
  //    blend_factors is null;
  //  - a given stream is shorter than end (size < end);
  //  - a stride is zero or not a multiple of its value size (sizeof(T) for 3-vectors, 2 for indices,
  //    4 for weights and blend factors), a component stride is zero or not a multiple of sizeof(T), or
  //    a data pointer is not aligned to its value type;
  //  - joint_indices or joint_weights has stride < k values (one vertex's influences would overlap the
  //    next's);
  //  - an output stream's vertices overlap each other: neither stride >= 3 × component_stride nor
  //    component_stride >= size × stride.
  // An empty range (begin == end) with valid fields is ok and Run() does nothing.
  Status Validate() const;

  // Validates, then skins [begin, end). Allocates nothing.
  Status Run() const;
};
using SkinningJobF = SkinningJob<float>;
using SkinningJobD = SkinningJob<double>;

// Scans [begin, end) of a job's indices: fails (kOutOfRange, naming the vertex) where a joint index with
// non-zero weight is ≥ palette->num_joints(). Precondition: job.Validate() is ok.
template <typename T>
Status ValidateJointIndices(const SkinningJob<T>& job);

// ---- Threads -------------------------------------------------------------------------------------------

// A callable reference (no allocation, no ownership): what a ParallelRunner calls for each task.
class TaskRef {
 public:
  template <typename F>
  TaskRef(const F& f)  // NOLINT: implicit, like std::function_ref
      : ctx_(&f), call_([](const void* c, int i) { (*static_cast<const F*>(c))(i); }) {}
  void operator()(int i) const { call_(ctx_, i); }

 private:
  const void* ctx_;
  void (*call_)(const void*, int);
};

// What RunParallel needs from a thread pool. Wrap your engine's job system in one to share its threads.
class ParallelRunner {
 public:
  virtual ~ParallelRunner() = default;
  // Threads that may run tasks at once (including the caller, if it helps).
  virtual int num_threads() const = 0;
  // Calls task(i) exactly once for every i in [0, num_tasks), possibly concurrently, and returns when
  // every call has returned.
  virtual void ParallelFor(int num_tasks, TaskRef task) = 0;
};

// A fixed set of std::thread workers created once; ParallelFor runs tasks on them and on the calling
// thread. ParallelFor allocates nothing; concurrent ParallelFor calls on one pool run one after the other.
// After a call, workers (and the caller waiting for them) spin for up to `spin` (pause instructions, the
// clock read every 64) before sleeping on a condition variable: back-to-back calls (many meshes a frame,
// one solver iteration after another) then start without a wake-up, which costs tens of microseconds
// on a virtual machine; an idle pool sleeps. A sleeping worker is woken with one notify per call.
class ThreadPool final : public ParallelRunner {
 public:
  static constexpr std::chrono::microseconds kDefaultSpin{50};
  // num_threads >= 1 threads in all: the caller plus num_threads - 1 workers; spin >= 0 (0: sleep at once).
  explicit ThreadPool(int num_threads, std::chrono::microseconds spin = kDefaultSpin);
  ~ThreadPool() override;
  ThreadPool(const ThreadPool&) = delete;
  ThreadPool& operator=(const ThreadPool&) = delete;

  int num_threads() const override { return static_cast<int>(workers_.size()) + 1; }
  void ParallelFor(int num_tasks, TaskRef task) override;

 private:
  void WorkerLoop();

  // Spins up to spin_ until done() holds; returns whether it did.
  template <typename Done>
  bool SpinUntil(Done done) const;

  std::vector<std::thread> workers_;
  std::chrono::microseconds spin_;
  std::mutex call_mutex_;  // one ParallelFor at a time
  std::mutex mutex_;
  std::condition_variable wake_, done_;
  const TaskRef* task_ = nullptr;
  int num_tasks_ = 0;
  int next_ = 0;                        // next task index to hand out (under mutex_)
  std::atomic<int> remaining_{0};       // tasks not yet finished (written under mutex_)
  std::atomic<unsigned> generation_{0};  // one per call (written under mutex_, spun on without it)
  int sleepers_ = 0;                    // workers waiting on wake_ (under mutex_)
  bool caller_sleeps_ = false;          // the caller waits on done_ (under mutex_)
  std::atomic<bool> stop_{false};
};

// Validates `job` once, then skins [begin, end) on `runner` (inline on the calling thread when runner is
// null or num_threads <= 1), split into contiguous ranges of whole 32-vertex blocks: up to 4 per thread,
// none under 2048 vertices unless that leaves fewer ranges than threads. The runner hands them to whichever
// thread is free, so a thread that starts late or runs on a busy core does not hold up the call. Bitwise
// identical to job.Run(). Fails with job.Validate()'s status, or kInvalidArgument when num_threads < 1.
template <typename T>
Status RunParallel(const SkinningJob<T>& job, ParallelRunner* runner, int num_threads);

// ---- Partitioning by influence count -------------------------------------------------------------------

// A mesh's vertices grouped by how many non-zero influences they have, so that each group can run as
// one job with the smallest k.
struct InfluencePartition {
  // order[i] = original index of the vertex at position i of the partitioned mesh (stable within a group).
  std::vector<uint32_t> order;
  // ranges[k] = [begin, end) in `order` of the vertices with exactly k non-zero weights (k = 0 .. 8;
  // k = 0: all weights zero, such vertices skin to the origin under LBS).
  struct Range { size_t begin = 0, end = 0; };
  Range ranges[kMaxJobInfluences + 1];
  // The weights permuted by `order`, each row's non-zero influences first (their slot order kept), with
  // the input's k slots: run group k with influences = k over these rows (stride: input k values).
  SkinWeights weights;
};

// Fails (kInvalidArgument) when weights.Validate(65535) fails or a vertex has more than
// kMaxJobInfluences non-zero weights (prune with SkinWeights::TopK first).
Result<InfluencePartition> PartitionByInfluenceCount(const SkinWeights& weights);

// ---- Internal: dispatch, for tests and benchmarks ------------------------------------------------------

namespace internal {
enum class SkinningIsa { kBaseline = 0, kAvx2 = 1, kAvx512 = 2 };
const char* SkinningIsaName(SkinningIsa isa);  // "baseline", "avx2", "avx512"
// Whether this build holds the path and this CPU can run it (baseline: always).
bool IsaSupported(SkinningIsa isa);
// The path Run() uses: the override when set, else the best supported one.
SkinningIsa ActiveIsa();
// Forces a path for every job in the process (tests); returns false, changing nothing, when the path is
// not supported. ClearIsaOverride() returns to automatic selection.
bool SetIsaOverride(SkinningIsa isa);
void ClearIsaOverride();
// Vertices per block in the kernels (ranges split on multiples of it).
inline constexpr int kSkinningBlock = 32;
}  // namespace internal

}  // namespace rigsolve
