// The batch skinning kernels for AVX-512 (F, VL, BW, DQ) + FMA with 512-bit vectors, selected at run
// time (skinning_job.cc) on CPUs that have them. See skinning_kernels_avx2.cc for the pragma's place.
#include "skinning_kernels.h"  // defines RIGSOLVE_SKIN_X86_KERNELS on x86-64 with GCC or Clang

#if defined(RIGSOLVE_SKIN_X86_KERNELS)
#if defined(__clang__)
#pragma clang attribute push(__attribute__((target("avx512f,avx512vl,avx512bw,avx512dq,fma,prefer-vector-width=512"))), apply_to = function)
#else
#pragma GCC target("avx512f,avx512vl,avx512bw,avx512dq,fma,prefer-vector-width=512")
#endif
#define RIGSOLVE_KERNEL_VECTOR_BYTES 64
#if !defined(RIGSOLVE_KERNEL_METHOD) || !defined(RIGSOLVE_KERNEL_TABLE)
#error "compile the units skin/CMakeLists.txt generates (one per method), not this file"
#endif
#include "skinning_kernels_impl.h"
#if defined(__clang__)
#pragma clang attribute pop
#endif
#endif
