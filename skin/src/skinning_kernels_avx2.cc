// The batch skinning kernels for AVX2 + FMA, selected at run time (skinning_job.cc) on CPUs that have
// them. The target pragma comes before every include, so that all code in this unit is AVX2 code and
// the library itself needs no -mavx2 / -march flag.
#include "skinning_kernels.h"  // defines RIGSOLVE_SKIN_X86_KERNELS on x86-64 with GCC or Clang

#if defined(RIGSOLVE_SKIN_X86_KERNELS)
#if defined(__clang__)
#pragma clang attribute push(__attribute__((target("avx2,fma"))), apply_to = function)
#else
#pragma GCC target("avx2,fma")
#endif
#define RIGSOLVE_KERNEL_VECTOR_BYTES 32
#if !defined(RIGSOLVE_KERNEL_METHOD) || !defined(RIGSOLVE_KERNEL_TABLE)
#error "compile the units skin/CMakeLists.txt generates (one per method), not this file"
#endif
#include "skinning_kernels_impl.h"
#if defined(__clang__)
#pragma clang attribute pop
#endif
#endif
