// The batch skinning kernels for the build's baseline instruction set (x86-64: SSE2), always present.
#define RIGSOLVE_KERNEL_VECTOR_BYTES 16
#define RIGSOLVE_KERNEL_TABLE kKernelsBaseline
#include "skinning_kernels_impl.h"
