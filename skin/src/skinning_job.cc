#include "rigsolve/skin/skinning_job.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <limits>
#include <new>
#include <string>
#include <utility>

#include "rigsolve/skin/rigid_stretch.h"
#include "skinning_kernels.h"

namespace rigsolve {

// ---- Palette -------------------------------------------------------------------------------------------

template <typename T>
void SkinningPalette<T>::Free::operator()(T* p) const {
  ::operator delete(p, std::align_val_t(64));
}

template <typename T>
void SkinningPalette<T>::Allocate(int num_joints) {
  num_joints_ = std::max(num_joints, 0);
  const size_t entries = static_cast<size_t>(num_joints_) + 1;
  const size_t n = entries * (kLinearEntry + kRigidEntry);
  T* p = static_cast<T*>(::operator new(n * sizeof(T), std::align_val_t(64)));
  std::fill(p, p + n, T(0));
  storage_.reset(p);
  linear_ = p;
  rigid_ = p + entries * kLinearEntry;  // kLinearEntry * sizeof(T) is a multiple of 64
}

template <typename T>
SkinningPalette<T>::SkinningPalette(int num_joints) {
  Allocate(num_joints);
}

template <typename T>
SkinningPalette<T>::SkinningPalette(const SkinningPalette& other) {
  *this = other;
}

template <typename T>
SkinningPalette<T>& SkinningPalette<T>::operator=(const SkinningPalette& other) {
  if (this == &other) return *this;
  if (!other.storage_) {
    storage_.reset();
    linear_ = rigid_ = nullptr;
    num_joints_ = 0;
  } else {
    if (!storage_ || num_joints_ != other.num_joints_) Allocate(other.num_joints_);
    const size_t n = (static_cast<size_t>(num_joints_) + 1) * (kLinearEntry + kRigidEntry);
    std::copy(other.storage_.get(), other.storage_.get() + n, storage_.get());
  }
  ready_ = other.ready_;
  contents_ = other.contents_;
  identity_stretch_ = other.identity_stretch_;
  one_hemisphere_ = other.one_hemisphere_;
  symmetric_stretch_ = other.symmetric_stretch_;
  return *this;
}

template <typename T>
SkinningPalette<T>::SkinningPalette(SkinningPalette&& other) noexcept {
  *this = std::move(other);
}

template <typename T>
SkinningPalette<T>& SkinningPalette<T>::operator=(SkinningPalette&& other) noexcept {
  if (this == &other) return *this;
  storage_ = std::move(other.storage_);
  linear_ = other.linear_;
  rigid_ = other.rigid_;
  num_joints_ = other.num_joints_;
  ready_ = other.ready_;
  contents_ = other.contents_;
  identity_stretch_ = other.identity_stretch_;
  one_hemisphere_ = other.one_hemisphere_;
  symmetric_stretch_ = other.symmetric_stretch_;
  other.linear_ = other.rigid_ = nullptr;
  other.num_joints_ = 0;
  other.ready_ = false;
  other.identity_stretch_ = false;
  other.one_hemisphere_ = false;
  other.symmetric_stretch_ = false;
  return *this;
}

template <typename T>
Status SkinningPalette<T>::Update(std::span<const Affine3<float>> skinning, PaletteContents contents) {
  return UpdateImpl<float>(skinning, contents);
}

template <typename T>
Status SkinningPalette<T>::Update(std::span<const Affine3<double>> skinning, PaletteContents contents) {
  return UpdateImpl<double>(skinning, contents);
}

// Whether the stored rotations (real parts, signs already canonicalised against joint 0) are pairwise
// at least kHemisphereMinDot apart from orthogonal: q_a · q_b >= kHemisphereMinDot for every pair, so
// that a kernel's float dot product of any two (error below 1e-6) is positive and DQS's sign alignment
// keeps every sign. Exact pairwise test up to kHemisphereExactJoints joints; beyond, the O(J) sufficient
// test that every rotation lies within 44.9° (in S³) of their normalised mean, so that any two lie
// within 89.8° of each other (dot >= 0.0028).
template <typename T>
bool SkinningPalette<T>::RotationsInOneHemisphere() const {
  const auto real = [this](int j, int c) { return double(rigid_[size_t(j) * kRigidEntry + kRigidRealOffset + c]); };
  const auto dot = [&](int a, int b) {
    return real(a, 0) * real(b, 0) + real(a, 1) * real(b, 1) + real(a, 2) * real(b, 2) + real(a, 3) * real(b, 3);
  };
  if (num_joints_ <= kHemisphereExactJoints) {
    for (int a = 0; a < num_joints_; ++a) {
      for (int b = a + 1; b < num_joints_; ++b) {
        if (!(dot(a, b) >= kHemisphereMinDot)) return false;
      }
    }
    return true;
  }
  double mean[4] = {0, 0, 0, 0};
  for (int j = 0; j < num_joints_; ++j) {
    for (int c = 0; c < 4; ++c) mean[c] += real(j, c);
  }
  const double norm = std::sqrt(mean[0] * mean[0] + mean[1] * mean[1] + mean[2] * mean[2] + mean[3] * mean[3]);
  if (!(norm > 0)) return false;
  for (int j = 0; j < num_joints_; ++j) {
    const double d = (real(j, 0) * mean[0] + real(j, 1) * mean[1] + real(j, 2) * mean[2] + real(j, 3) * mean[3]) / norm;
    if (!(d >= 0.708)) return false;  // cos 44.9°
  }
  return true;
}

template <typename T>
template <typename U>
Status SkinningPalette<T>::UpdateImpl(std::span<const Affine3<U>> skinning, PaletteContents contents) {
  ready_ = false;
  identity_stretch_ = false;
  one_hemisphere_ = false;
  symmetric_stretch_ = false;
  if (static_cast<int>(skinning.size()) != num_joints_ || !storage_) {
    return InvalidArgument("SkinningPalette::Update: " + std::to_string(skinning.size()) +
                           " skinning matrices for a palette of " + std::to_string(num_joints_) + " joints");
  }
  // A stretch this close to the identity (largest entry of S - I, T's epsilon) is stored as exactly the
  // identity: rounding in the polar split leaves rigid matrices a few ulp off it, which would otherwise
  // keep the kernels' fast path (every stretch the identity) from ever applying.
  const U identity_tolerance = U(kIdentityStretchUlps) * static_cast<U>(std::numeric_limits<T>::epsilon());
  bool all_identity = true, all_symmetric = true;
  Eigen::Matrix<U, 4, 1> first_real = Eigen::Matrix<U, 4, 1>::Zero();
  for (int j = 0; j < num_joints_; ++j) {
    const Affine3<U>& m = skinning[j];
    if (!m.matrix().allFinite()) {
      return InvalidArgument("SkinningPalette::Update: skinning matrix " + std::to_string(j) + " is not finite");
    }
    T* lin = linear_ + static_cast<size_t>(j) * kLinearEntry;
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 4; ++c) lin[4 * r + c] = static_cast<T>(m.matrix()(r, c));
    }
    for (int c = 12; c < kLinearEntry; ++c) lin[c] = T(0);  // the rotation, below, with kAll
    if (contents == PaletteContents::kAll) {
      const JointRigidStretch<U> split = SplitRigidStretch<U>(m);
      T* rig = rigid_ + static_cast<size_t>(j) * kRigidEntry;
      Eigen::Matrix<U, 4, 1> qr = split.dq.real.coeffs();  // x y z w
      Eigen::Matrix<U, 4, 1> qd = split.dq.dual.coeffs();
      // q and -q are the same motion, and every kernel result is even in each joint's sign (DQS aligns
      // signs to a pivot, and the maps are quadratic in it); the sign that agrees with joint 0's makes
      // one_hemisphere() hold wherever any choice of signs would.
      if (j == 0) first_real = qr;
      if (qr.dot(first_real) < U(0)) qr = -qr, qd = -qd;
      const bool identity =
          (split.stretch - Matrix3<U>::Identity()).cwiseAbs().maxCoeff() <= identity_tolerance;
      all_identity = all_identity && identity;
      const Matrix3<U> stretch = identity ? Matrix3<U>::Identity() : split.stretch;
      for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) rig[kRigidStretchOffset + 3 * r + c] = static_cast<T>(stretch(r, c));
      }
      // S is symmetric up to the split's rounding unless A is singular (rigid_stretch.h: S = A there).
      const U asymmetry = (stretch - stretch.transpose()).cwiseAbs().maxCoeff();
      all_symmetric = all_symmetric && asymmetry <= U(kSymmetricStretchUlps) *
                                                        std::numeric_limits<U>::epsilon() *
                                                        stretch.cwiseAbs().maxCoeff();
      const Matrix3<U> sym = (stretch + stretch.transpose()) * U(0.5);
      const U upper[6] = {sym(0, 0), sym(0, 1), sym(0, 2), sym(1, 1), sym(1, 2), sym(2, 2)};
      for (int c = 0; c < 6; ++c) rig[c] = static_cast<T>(upper[c]);
      for (int c = 0; c < 4; ++c) rig[kRigidRealOffset + c] = lin[12 + c] = static_cast<T>(qr[c]);
      for (int c = 0; c < 4; ++c) rig[kRigidRealOffset + 4 + c] = static_cast<T>(qd[c]);
    }
  }
  contents_ = contents;
  identity_stretch_ = contents == PaletteContents::kAll && all_identity;
  one_hemisphere_ = contents == PaletteContents::kAll && RotationsInOneHemisphere();
  symmetric_stretch_ = contents == PaletteContents::kAll && all_symmetric;
  ready_ = true;
  return Status::Ok();
}

template class SkinningPalette<float>;
template class SkinningPalette<double>;

// ---- Dispatch ------------------------------------------------------------------------------------------

namespace internal {
namespace {

static_assert(kSkinningBlock == 32, "skinning_kernels_impl.h's kB must match");

std::atomic<int> g_isa_override{-1};

bool CpuRuns(SkinningIsa isa) {
  switch (isa) {
    case SkinningIsa::kBaseline:
      return true;
#if defined(RIGSOLVE_SKIN_X86_KERNELS)
    case SkinningIsa::kAvx2:
      __builtin_cpu_init();
      return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
    case SkinningIsa::kAvx512:
      __builtin_cpu_init();
      return __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512vl") &&
             __builtin_cpu_supports("avx512bw") && __builtin_cpu_supports("avx512dq") &&
             __builtin_cpu_supports("fma");
#endif
    default:
      return false;
  }
}

SkinningIsa BestIsa() {
  static const SkinningIsa best = CpuRuns(SkinningIsa::kAvx512) ? SkinningIsa::kAvx512
                                  : CpuRuns(SkinningIsa::kAvx2) ? SkinningIsa::kAvx2
                                                                : SkinningIsa::kBaseline;
  return best;
}

constexpr KernelTable kKernelsBaseline{{&kKernelsBaselineLbs, &kKernelsBaselineDqs, &kKernelsBaselineCor, &kKernelsBaselineBlend}};
#if defined(RIGSOLVE_SKIN_X86_KERNELS)
constexpr KernelTable kKernelsAvx2{{&kKernelsAvx2Lbs, &kKernelsAvx2Dqs, &kKernelsAvx2Cor, &kKernelsAvx2Blend}};
constexpr KernelTable kKernelsAvx512{{&kKernelsAvx512Lbs, &kKernelsAvx512Dqs, &kKernelsAvx512Cor, &kKernelsAvx512Blend}};
#endif

const KernelTable& Table(SkinningIsa isa) {
  switch (isa) {
#if defined(RIGSOLVE_SKIN_X86_KERNELS)
    case SkinningIsa::kAvx2: return kKernelsAvx2;
    case SkinningIsa::kAvx512: return kKernelsAvx512;
#endif
    default: return kKernelsBaseline;
  }
}

}  // namespace

const char* SkinningIsaName(SkinningIsa isa) {
  switch (isa) {
    case SkinningIsa::kBaseline: return "baseline";
    case SkinningIsa::kAvx2: return "avx2";
    case SkinningIsa::kAvx512: return "avx512";
  }
  return "unknown";
}

bool IsaSupported(SkinningIsa isa) { return CpuRuns(isa); }

SkinningIsa ActiveIsa() {
  const int o = g_isa_override.load(std::memory_order_relaxed);
  return o >= 0 ? static_cast<SkinningIsa>(o) : BestIsa();
}

bool SetIsaOverride(SkinningIsa isa) {
  if (!IsaSupported(isa)) return false;
  g_isa_override.store(static_cast<int>(isa), std::memory_order_relaxed);
  return true;
}

void ClearIsaOverride() { g_isa_override.store(-1, std::memory_order_relaxed); }

}  // namespace internal

// ---- Validation ----------------------------------------------------------------------------------------

namespace {

template <typename S>
bool Aligned(const void* p) {
  return reinterpret_cast<uintptr_t>(p) % alignof(S) == 0;
}

template <typename T, typename V>
Status CheckVec3(const char* name, const Vec3Stream<V>& s, size_t end, bool output) {
  const std::string n = std::string("SkinningJob.") + name;
  if (s.size < end) {
    return InvalidArgument(n + " holds " + std::to_string(s.size) + " vertices; the range ends at " +
                           std::to_string(end));
  }
  if (s.stride == 0 || s.stride % sizeof(T) != 0) {
    return InvalidArgument(n + ": stride " + std::to_string(s.stride) + " is not a positive multiple of " +
                           std::to_string(sizeof(T)) + " bytes");
  }
  if (s.component_stride == 0 || s.component_stride % sizeof(T) != 0) {
    return InvalidArgument(n + ": component stride " + std::to_string(s.component_stride) +
                           " is not a positive multiple of " + std::to_string(sizeof(T)) + " bytes");
  }
  if (!Aligned<T>(s.data)) return InvalidArgument(n + ": data is not aligned to its value type");
  if (output && !(s.stride >= 3 * s.component_stride || s.component_stride >= s.size * s.stride)) {
    return InvalidArgument(n + ": stride " + std::to_string(s.stride) + " and component stride " +
                           std::to_string(s.component_stride) + " make vertices overlap");
  }
  return Status::Ok();
}

template <typename S>
Status CheckSpan(const char* name, const StridedSpan<const S>& s, size_t end, size_t values) {
  const std::string n = std::string("SkinningJob.") + name;
  if (s.size < end) {
    return InvalidArgument(n + " holds " + std::to_string(s.size) + " vertices; the range ends at " +
                           std::to_string(end));
  }
  if (s.stride == 0 || s.stride % sizeof(S) != 0) {
    return InvalidArgument(n + ": stride " + std::to_string(s.stride) + " is not a positive multiple of " +
                           std::to_string(sizeof(S)) + " bytes");
  }
  if (s.stride < values * sizeof(S)) {
    return InvalidArgument(n + ": stride " + std::to_string(s.stride) + " bytes is less than " +
                           std::to_string(values) + " values per vertex");
  }
  if (!Aligned<S>(s.data)) return InvalidArgument(n + ": data is not aligned to its value type");
  return Status::Ok();
}

template <typename T>
internal::KernelArgs<T> MakeArgs(const SkinningJob<T>& job) {
  internal::KernelArgs<T> a;
  a.linear = job.palette->linear_data();
  a.rigid = job.palette->rigid_data();
  a.num_joints = static_cast<uint32_t>(job.palette->num_joints());
  a.identity_stretch = job.palette->identity_stretch();
  a.direct_rigid_blend = job.palette->direct_rigid_blend();
  a.begin = job.begin;
  a.end = job.end;
  auto in = [](const Vec3Stream<const T>& s, const char** p, size_t* st, size_t* cs) {
    *p = reinterpret_cast<const char*>(s.data);
    *st = s.stride;
    *cs = s.component_stride;
  };
  in(job.in_positions, &a.pos, &a.pos_s, &a.pos_c);
  in(job.in_normals, &a.nrm, &a.nrm_s, &a.nrm_c);
  in(job.cor_centres, &a.cen, &a.cen_s, &a.cen_c);
  a.idx = reinterpret_cast<const char*>(job.joint_indices.data);
  a.idx_s = job.joint_indices.stride;
  a.wgt = reinterpret_cast<const char*>(job.joint_weights.data);
  a.wgt_s = job.joint_weights.stride;
  a.alpha = reinterpret_cast<const char*>(job.blend_factors.data);
  a.alpha_s = job.blend_factors.stride;
  a.opos = reinterpret_cast<char*>(job.out_positions.data);
  a.opos_s = job.out_positions.stride;
  a.opos_c = job.out_positions.component_stride;
  a.onrm = reinterpret_cast<char*>(job.out_normals.data);
  a.onrm_s = job.out_normals.stride;
  a.onrm_c = job.out_normals.component_stride;
  return a;
}

template <typename T>
internal::KernelFn<T> PickKernel(const internal::KernelTable& table, SkinningMethod method, bool normals, int k) {
  const internal::MethodKernels& kernels = *table.method[static_cast<int>(method)];
  if constexpr (std::is_same_v<T, float>) {
    return kernels.f[normals ? 1 : 0][k - 1];
  } else {
    return kernels.d[normals ? 1 : 0][k - 1];
  }
}

// Skins [job.begin, job.end) without validating (the caller has).
template <typename T>
void RunUnchecked(const SkinningJob<T>& job) {
  if (job.begin >= job.end) return;
  const internal::KernelTable& table = internal::Table(internal::ActiveIsa());
  PickKernel<T>(table, job.method, !job.in_normals.empty(), job.influences)(MakeArgs(job));
}

}  // namespace

template <typename T>
Status SkinningJob<T>::Validate() const {
  if (influences < 1 || influences > kMaxJobInfluences) {
    return InvalidArgument("SkinningJob.influences is " + std::to_string(influences) + "; expected 1 to " +
                           std::to_string(kMaxJobInfluences));
  }
  if (palette == nullptr) return InvalidArgument("SkinningJob.palette is null");
  if (!palette->ready()) {
    return InvalidArgument("SkinningJob.palette is not ready (Update() was not called or failed)");
  }
  if (method != SkinningMethod::kLbs && !palette->has_rigid()) {
    return InvalidArgument(std::string("SkinningJob: method ") + SkinningMethodName(method) +
                           " needs a palette updated with PaletteContents::kAll");
  }
  if (begin > end) {
    return InvalidArgument("SkinningJob: begin " + std::to_string(begin) + " is after end " + std::to_string(end));
  }
  if (in_positions.data == nullptr) return InvalidArgument("SkinningJob.in_positions is null");
  if (out_positions.data == nullptr) return InvalidArgument("SkinningJob.out_positions is null");
  if (joint_indices.data == nullptr) return InvalidArgument("SkinningJob.joint_indices is null");
  if (joint_weights.data == nullptr) return InvalidArgument("SkinningJob.joint_weights is null");
  if ((in_normals.data == nullptr) != (out_normals.data == nullptr)) {
    return InvalidArgument(in_normals.data == nullptr ? "SkinningJob.out_normals is given without in_normals"
                                                      : "SkinningJob.in_normals is given without out_normals");
  }
  if (method == SkinningMethod::kCor && cor_centres.data == nullptr) {
    return InvalidArgument("SkinningJob.cor_centres is null; method cor needs a centre per vertex");
  }
  if (method == SkinningMethod::kBlend && blend_factors.data == nullptr) {
    return InvalidArgument("SkinningJob.blend_factors is null; method blend needs a factor per vertex");
  }
  RIGSOLVE_RETURN_IF_ERROR(CheckVec3<T>("in_positions", in_positions, end, false));
  RIGSOLVE_RETURN_IF_ERROR(CheckVec3<T>("out_positions", out_positions, end, true));
  if (in_normals.data != nullptr) {
    RIGSOLVE_RETURN_IF_ERROR(CheckVec3<T>("in_normals", in_normals, end, false));
    RIGSOLVE_RETURN_IF_ERROR(CheckVec3<T>("out_normals", out_normals, end, true));
  }
  RIGSOLVE_RETURN_IF_ERROR(CheckSpan<uint16_t>("joint_indices", joint_indices, end, influences));
  RIGSOLVE_RETURN_IF_ERROR(CheckSpan<float>("joint_weights", joint_weights, end, influences));
  if (method == SkinningMethod::kCor) {
    RIGSOLVE_RETURN_IF_ERROR(CheckVec3<T>("cor_centres", cor_centres, end, false));
  }
  if (method == SkinningMethod::kBlend) {
    RIGSOLVE_RETURN_IF_ERROR(CheckSpan<float>("blend_factors", blend_factors, end, 1));
  }
  return Status::Ok();
}

template <typename T>
Status SkinningJob<T>::Run() const {
  RIGSOLVE_RETURN_IF_ERROR(Validate());
  RunUnchecked(*this);
  return Status::Ok();
}

template struct SkinningJob<float>;
template struct SkinningJob<double>;

template <typename T>
Status ValidateJointIndices(const SkinningJob<T>& job) {
  const size_t nj = static_cast<size_t>(job.palette->num_joints());
  const char* idx = reinterpret_cast<const char*>(job.joint_indices.data);
  const char* wgt = reinterpret_cast<const char*>(job.joint_weights.data);
  for (size_t v = job.begin; v < job.end; ++v) {
    const uint16_t* ji = reinterpret_cast<const uint16_t*>(idx + v * job.joint_indices.stride);
    const float* wi = reinterpret_cast<const float*>(wgt + v * job.joint_weights.stride);
    for (int i = 0; i < job.influences; ++i) {
      if (wi[i] != 0.0f && ji[i] >= nj) {
        return OutOfRange("vertex " + std::to_string(v) + ": joint index " + std::to_string(ji[i]) +
                          " is past the palette's " + std::to_string(nj) + " joints");
      }
    }
  }
  return Status::Ok();
}

template Status ValidateJointIndices<float>(const SkinningJob<float>&);
template Status ValidateJointIndices<double>(const SkinningJob<double>&);

// ---- Threads -------------------------------------------------------------------------------------------

ThreadPool::ThreadPool(int num_threads, std::chrono::microseconds spin)
    : spin_(std::max(spin, std::chrono::microseconds(0))) {
  const int workers = std::max(num_threads, 1) - 1;
  workers_.reserve(workers);
  for (int i = 0; i < workers; ++i) workers_.emplace_back([this] { WorkerLoop(); });
}

ThreadPool::~ThreadPool() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  wake_.notify_all();
  for (std::thread& t : workers_) t.join();
}

namespace {
inline void CpuRelax() {
#if defined(__x86_64__) || defined(__i386__)
  __builtin_ia32_pause();
#else
  std::this_thread::yield();
#endif
}
}  // namespace

template <typename Done>
bool ThreadPool::SpinUntil(Done done) const {
  if (spin_.count() == 0) return done();
  const auto deadline = std::chrono::steady_clock::now() + spin_;
  for (;;) {
    for (int i = 0; i < 64; ++i) {
      if (done()) return true;
      CpuRelax();
    }
    if (std::chrono::steady_clock::now() >= deadline) return done();
  }
}

void ThreadPool::WorkerLoop() {
  unsigned seen = 0;
  for (;;) {
    const auto called = [&] {
      return stop_.load(std::memory_order_acquire) || generation_.load(std::memory_order_acquire) != seen;
    };
    unsigned gen;
    if (!SpinUntil(called)) {
      std::unique_lock<std::mutex> lock(mutex_);
      ++sleepers_;
      wake_.wait(lock, called);
      --sleepers_;
    }
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (stop_) return;
      seen = gen = generation_;
    }
    for (;;) {  // take tasks of this call (generation `gen`) until none is left
      const TaskRef* task;
      int i;
      {
        std::lock_guard<std::mutex> lock(mutex_);
        if (generation_ != gen || task_ == nullptr || next_ >= num_tasks_) break;
        i = next_++;
        task = task_;
      }
      (*task)(i);
      std::lock_guard<std::mutex> lock(mutex_);
      if (--remaining_ == 0 && caller_sleeps_) done_.notify_all();
    }
  }
}

void ThreadPool::ParallelFor(int num_tasks, TaskRef task) {
  if (num_tasks <= 0) return;
  if (workers_.empty() || num_tasks == 1) {
    for (int i = 0; i < num_tasks; ++i) task(i);
    return;
  }
  std::lock_guard<std::mutex> call(call_mutex_);
  bool wake;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    task_ = &task;
    num_tasks_ = num_tasks;
    next_ = 0;
    remaining_ = num_tasks;
    ++generation_;
    wake = sleepers_ > 0;
  }
  if (wake) wake_.notify_all();  // spinning workers see generation_ change by themselves
  for (;;) {  // the caller works too
    int i;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (next_ >= num_tasks_) break;
      i = next_++;
    }
    task(i);
    std::lock_guard<std::mutex> lock(mutex_);
    --remaining_;
  }
  const auto finished = [&] { return remaining_.load(std::memory_order_acquire) == 0; };
  if (!SpinUntil(finished)) {
    std::unique_lock<std::mutex> lock(mutex_);
    caller_sleeps_ = true;
    done_.wait(lock, finished);
    caller_sleeps_ = false;
  }
  std::lock_guard<std::mutex> lock(mutex_);
  task_ = nullptr;
}

template <typename T>
Status RunParallel(const SkinningJob<T>& job, ParallelRunner* runner, int num_threads) {
  if (num_threads < 1) {
    return InvalidArgument("RunParallel: num_threads is " + std::to_string(num_threads) + "; expected >= 1");
  }
  RIGSOLVE_RETURN_IF_ERROR(job.Validate());
  const size_t n = job.end - job.begin;
  const size_t block = internal::kSkinningBlock;
  const size_t blocks = (n + block - 1) / block;
  // A few ranges per thread, taken by whichever thread is free, so that a thread that starts late or runs
  // on a busy core hands its share to the others instead of holding the call (docs/benchmarks.md: two
  // threads x one at 100k); kMinTaskBlocks keeps taking a range cheap against skinning it.
  constexpr size_t kTasksPerThread = 4, kMinTaskBlocks = 64;
  const size_t threads = static_cast<size_t>(num_threads);
  const size_t tasks =
      std::min({blocks, threads * kTasksPerThread, std::max(threads, blocks / kMinTaskBlocks)});
  if (runner == nullptr || tasks <= 1) {
    RunUnchecked(job);
    return Status::Ok();
  }
  const size_t per_task = (blocks + tasks - 1) / tasks * block;  // whole blocks per range
  runner->ParallelFor(static_cast<int>(tasks), [&](int t) {
    SkinningJob<T> part = job;
    part.begin = job.begin + static_cast<size_t>(t) * per_task;
    part.end = std::min(job.end, part.begin + per_task);
    if (part.begin < part.end) RunUnchecked(part);
  });
  return Status::Ok();
}

template Status RunParallel<float>(const SkinningJob<float>&, ParallelRunner*, int);
template Status RunParallel<double>(const SkinningJob<double>&, ParallelRunner*, int);

// ---- Partitioning --------------------------------------------------------------------------------------

Result<InfluencePartition> PartitionByInfluenceCount(const SkinWeights& weights) {
  RIGSOLVE_RETURN_IF_ERROR(weights.Validate(65535));
  const int nv = weights.num_vertices();
  const int k = weights.influences;
  std::vector<uint8_t> count(nv);
  size_t histogram[kMaxJobInfluences + 1] = {};
  for (int v = 0; v < nv; ++v) {
    int c = 0;
    for (int i = 0; i < k; ++i) c += weights.weight(v, i) != 0.0f;
    if (c > kMaxJobInfluences) {
      return InvalidArgument("vertex " + std::to_string(v) + " has " + std::to_string(c) +
                             " non-zero weights; at most " + std::to_string(kMaxJobInfluences) +
                             " (prune with SkinWeights::TopK)");
    }
    count[v] = static_cast<uint8_t>(c);
    ++histogram[c];
  }
  InfluencePartition out;
  size_t at = 0;
  for (int c = 0; c <= kMaxJobInfluences; ++c) {
    out.ranges[c].begin = at;
    at += histogram[c];
    out.ranges[c].end = at;
  }
  out.order.resize(nv);
  size_t fill[kMaxJobInfluences + 1];
  for (int c = 0; c <= kMaxJobInfluences; ++c) fill[c] = out.ranges[c].begin;
  for (int v = 0; v < nv; ++v) out.order[fill[count[v]]++] = static_cast<uint32_t>(v);
  out.weights = SkinWeights::Zeros(nv, k);
  for (int p = 0; p < nv; ++p) {
    const int v = static_cast<int>(out.order[p]);
    int slot = 0;
    for (int i = 0; i < k; ++i) {
      if (weights.weight(v, i) == 0.0f) continue;
      out.weights.joint(p, slot) = weights.joint(v, i);
      out.weights.weight(p, slot) = weights.weight(v, i);
      ++slot;
    }
  }
  return out;
}

}  // namespace rigsolve
