// Internal: the batch skinning kernels' calling convention and the per-ISA kernel tables.
//
// The kernels live in skinning_kernels_impl.h, compiled once per instruction set (baseline x86-64,
// AVX2+FMA, AVX-512) and method, each in its own translation unit under its own `#pragma GCC target`. Each unit keeps its code in an
// anonymous namespace and includes no Eigen or other header-only library, so that no inline function
// compiled for AVX2/AVX-512 can be merged (by the linker's COMDAT folding) into code that runs on a
// baseline CPU. Only the tables below have external linkage.
#pragma once

#include <cstddef>
#include <cstdint>

// AVX2 and AVX-512 kernels are built on x86-64 with GCC or Clang (target pragmas); elsewhere, and when
// CMake's RIGSOLVE_SKIN_SIMD is off (the sanitizer build: they take minutes to compile under ASan),
// only the baseline table exists.
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__)) && !defined(RIGSOLVE_SKIN_NO_SIMD)
#define RIGSOLVE_SKIN_X86_KERNELS 1
#endif

namespace rigsolve::internal {

// Everything a kernel reads: raw pointers and byte strides, already validated by SkinningJob.
template <typename T>
struct KernelArgs {
  const T* linear = nullptr;  // (J + 1) x 16 palette entries (see SkinningPalette)
  const T* rigid = nullptr;   // (J + 1) x 32, or null for LBS-only palettes
  uint32_t num_joints = 0;    // J: indices >= J read entry J (all zero)
  bool identity_stretch = false;  // every rigid entry's stretch is exactly I: skip the stretch blend
  bool direct_rigid_blend = false;  // no sign to align: blend the dual quaternions directly (float)
  size_t begin = 0, end = 0;
  const char* pos = nullptr; size_t pos_s = 0, pos_c = 0;
  const char* nrm = nullptr; size_t nrm_s = 0, nrm_c = 0;
  const char* idx = nullptr; size_t idx_s = 0;
  const char* wgt = nullptr; size_t wgt_s = 0;
  const char* cen = nullptr; size_t cen_s = 0, cen_c = 0;
  const char* alpha = nullptr; size_t alpha_s = 0;
  char* opos = nullptr; size_t opos_s = 0, opos_c = 0;
  char* onrm = nullptr; size_t onrm_s = 0, onrm_c = 0;
};

template <typename T>
using KernelFn = void (*)(const KernelArgs<T>&);

inline constexpr int kNumKernelMethods = 4;  // SkinningMethod's order: lbs, dqs, cor, blend
inline constexpr int kKernelMaxK = 8;

// One method's kernels for one instruction set: [with normals][k - 1].
struct MethodKernels {
  KernelFn<float> f[2][kKernelMaxK];
  KernelFn<double> d[2][kKernelMaxK];
};

// An instruction set's kernels, SkinningMethod's order.
struct KernelTable {
  const MethodKernels* method[kNumKernelMethods];
};

// Each defined in its own unit: skinning_kernels_<isa>.cc compiled once per method (skin/CMakeLists.txt
// generates the 4 x 3 units, so that they build in parallel; one unit per instruction set took minutes).
// The AVX2 and AVX-512 ones exist on x86-64 only.
#define RIGSOLVE_DECLARE_KERNELS(isa) \
  extern const MethodKernels kKernels##isa##Lbs, kKernels##isa##Dqs, kKernels##isa##Cor, kKernels##isa##Blend;
RIGSOLVE_DECLARE_KERNELS(Baseline)
RIGSOLVE_DECLARE_KERNELS(Avx2)
RIGSOLVE_DECLARE_KERNELS(Avx512)
#undef RIGSOLVE_DECLARE_KERNELS

}  // namespace rigsolve::internal
