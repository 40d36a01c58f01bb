rigsolve_add_module(skin
  SOURCES src/skin_weights.cc src/lbs.cc src/weight_init.cc src/volume.cc src/cor.cc src/skin_mesh.cc src/skinning_job.cc
    src/skinning_kernels_baseline.cc src/skinning_kernels_avx2.cc src/skinning_kernels_avx512.cc
  PUBLIC_DEPS rigsolve::rig Threads::Threads)

# The AVX2 / AVX-512 kernel paths (runtime-dispatched). Off in the sanitizer preset, where they add
# minutes of compile time and test nothing the baseline path does not.
option(RIGSOLVE_SKIN_SIMD "Build the AVX2 and AVX-512 skinning kernels" ON)
if(NOT RIGSOLVE_SKIN_SIMD)
  target_compile_definitions(rigsolve_skin PRIVATE RIGSOLVE_SKIN_NO_SIMD)
endif()
