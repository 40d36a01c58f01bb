// The batch skinning kernels for the build's baseline instruction set (x86-64: SSE2), always present.
#define RIGSOLVE_KERNEL_VECTOR_BYTES 16
#if !defined(RIGSOLVE_KERNEL_METHOD) || !defined(RIGSOLVE_KERNEL_TABLE)
#error "compile the units skin/CMakeLists.txt generates (one per method), not this file"
#endif
#include "skinning_kernels_impl.h"
