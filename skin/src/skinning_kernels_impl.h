// Internal: the batch skinning kernels, written once and compiled per instruction set and method.
// Include only from a skinning_kernels_<isa>.cc that defines RIGSOLVE_KERNEL_VECTOR_BYTES (its native
// vector width: 16, 32 or 64) first, compiled from a unit that skin/CMakeLists.txt generates with
// RIGSOLVE_KERNEL_METHOD (0 LBS, 1 DQS, 2 CoR, 3 blend) and RIGSOLVE_KERNEL_TABLE (the MethodKernels
// object's name) defined.
//
// Shape of every kernel: the range is cut into blocks of kSkinningBlock vertices. Per block,
//   0. prefetch: the streams of the block 4 blocks ahead (inputs, and the outputs for writing);
//   1. load: the block's positions (normals, centres, blend factors) from their strided streams into
//      structure-of-arrays buffers, and its joint indices (clamped, as palette offsets) and weights
//      (Influences);
//   2. blend: per vertex, the k palette entries (16 values each) weighted and summed into one entry;
//      the loop over the 16 values is one 512-bit FMA per influence (AVX-512), two 256-bit (AVX2) or
//      four 128-bit (baseline); DQS / CoR / blend either blend the rigid entries' first 16 values
//      (stretch and dual quaternion) the same way (kDirect: the palette's direct_rigid_blend(), float only)
//      or stage each influence's dual quaternion, to align its sign across the block;
//      on the AVX-512 and AVX2 float paths the blended rows and the dual quaternions are then transposed to
//      component-major form by hand-written shuffles (TransposeRows8 / TransposeRows4);
//   3. transform: over the block's vertices in SoA form, entry -> affine map A|b -> position and normal
//      (aligning signs to each lane's pivot first, unless kDirect);
//      the compiler vectorises this loop across vertices (where the rows are still lane-major, reading
//      them transposes them with its own permutes);
//   4. store: SoA results to the strided output streams.
// Lanes past the end of the last block are zero-filled and computed but never stored, so every vertex
// goes through the same instructions wherever a range starts: results do not depend on how a mesh is
// split (RunParallel is bitwise equal to Run).
//
// No Eigen, no standard-library templates in here (see skinning_kernels.h); everything has internal
// linkage.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <type_traits>  // compile-time traits only: nothing with linkage

#include "skinning_kernels.h"

#if RIGSOLVE_KERNEL_VECTOR_BYTES >= 32
// Always-inline intrinsics only: no out-of-line code to merge across units. GCC 12's unmasked forms
// start from _mm512_undefined_ps(), which -Wmaybe-uninitialized reports where they are inlined.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
#include <immintrin.h>
#endif

#if !defined(RIGSOLVE_KERNEL_TABLE) || !defined(RIGSOLVE_KERNEL_VECTOR_BYTES)
#error "define RIGSOLVE_KERNEL_TABLE and RIGSOLVE_KERNEL_VECTOR_BYTES before including skinning_kernels_impl.h"
#endif

// No floating-point traps are relied on here; without this GCC may not speculate the arithmetic of
// `c ? a : b` and then cannot if-convert (and so vectorise) the transform loop. (A per-function
// optimisation flag, which a pragma can set, unlike -fno-math-errno.)
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC optimize("no-trapping-math")
#endif

// Every helper is forced inline into its kernel: the vectoriser needs the whole block loop in one body.
#define RIGSOLVE_KERNEL_INLINE inline __attribute__((always_inline))
#define RIGSOLVE_KERNEL_INLINE_LAMBDA __attribute__((always_inline))

namespace rigsolve::internal {
namespace {

constexpr int kB = 32;   // == kSkinningBlock (checked in skinning_job.cc)
constexpr int kL = 16;   // linear palette entry: 3x4 row-major + the rotation quaternion (zeros for LBS-only)
constexpr int kR = 32;   // rigid palette entry: sym. stretch 6, 2 zeros, real 4, dual 4, stretch 9, 7 zeros
constexpr int kQ = 8;    // offset of the real part in a rigid entry
constexpr int kS = 16;   // offset of the stretch S (row-major) in a rigid entry

enum Method { kLbs = 0, kDqs = 1, kCor = 2, kBlend = 3 };

// 1 / sqrt(x) for normal x > 0: a bit-level estimate (relative error < 3.5e-2) refined by Newton steps
// y <- y (3/2 - x y² / 2), whose error e becomes 1.5 e² each time: 3 steps for float (3e-11), 4 for
// double (1e-21) reach the type's precision (a few ulp from the rounded 1 / sqrt). Written so because GCC vectorises sqrt only
// under -fno-math-errno, which a target pragma cannot set, and these units are built with the
// library's flags.
RIGSOLVE_KERNEL_INLINE float RsqrtEstimate(float x) {
  uint32_t i;
  std::memcpy(&i, &x, sizeof(i));
  i = 0x5f3759dfu - (i >> 1);
  float y;
  std::memcpy(&y, &i, sizeof(y));
  return y;
}
RIGSOLVE_KERNEL_INLINE double RsqrtEstimate(double x) {
  uint64_t i;
  std::memcpy(&i, &x, sizeof(i));
  i = 0x5fe6eb50c7b537a9ull - (i >> 1);
  double y;
  std::memcpy(&y, &i, sizeof(y));
  return y;
}
template <typename T>
RIGSOLVE_KERNEL_INLINE T Rsqrt(T x) {
  T y = RsqrtEstimate(x);
  const T h = T(0.5) * x;
  y = y * (T(1.5) - h * y * y);
  y = y * (T(1.5) - h * y * y);
  y = y * (T(1.5) - h * y * y);
  if constexpr (sizeof(T) > 4) y = y * (T(1.5) - h * y * y);
  return y;
}

// Where the transform loop reads a block's per-lane rows from: lane-major (qs[i][v][0..7]: each
// influence's rigid parts, copied per vertex; lin[v][0..15]), which the vectoriser transposes as it
// reads them, or, on the AVX-512 and AVX2 float paths, component-major (qs[i][c][0..kB-1] straight from the
// palette; lins[c][0..kB-1] from lin), transposed by the hand-written shuffles of TransposeRows8 / TransposeRows4.
template <typename T>
constexpr bool kSoAParts = RIGSOLVE_KERNEL_VECTOR_BYTES >= 32 && std::is_same<T, float>::value;

template <typename T>
constexpr int PartIndex(int i, int v, int c) {
  return kSoAParts<T> ? (i * 8 + c) * kB + v : (i * kB + v) * 8 + c;
}

template <typename T, int K = 1>
struct alignas(64) Block {
  T lin[kB][kL];   // blended linear entries (LBS, CoR, blend)
  T str[kB][8];    // blended stretch s00 .. s21 (DQS, CoR, blend; unused with an identity-stretch palette;
                   // with kDirect the symmetric form s00 s01 s02 s11 s12 s22)
  T s22[kB];       // and its last value (identity-stretch palette: Σ w_i, the blend being (Σ w_i) I)
  T qs[K * kB * 8];  // each influence's real and dual parts (unweighted, not sign-aligned; see PartIndex);
                     // with kDirect, slot 0 holds the blended parts (TransposeBlendedParts)
  T dq[kB][8];     // with kDirect, the blended real and dual parts, lane-major
  T wv[K][kB];     // each influence's weight (1 on a stand-in pivot where all weights are zero)
  T px[kB], py[kB], pz[kB];
  T nx[kB], ny[kB], nz[kB];
  T cx[kB], cy[kB], cz[kB];
  T al[kB];
  T ox[kB], oy[kB], oz[kB];
  T onx[kB], ony[kB], onz[kB];
  T aff[12][kB];   // per-lane affine maps A|b (DQS, CoR, blend: computed in one pass, applied in another)
  T lins[12][kB];  // lin's 12 values component-major, where kSoAParts (TransposeLinear)
};

template <typename T>
RIGSOLVE_KERNEL_INLINE const T* At(const char* base, size_t v, size_t stride) {
  return reinterpret_cast<const T*>(base + v * stride);
}

// Strided 3-vectors to and from the block's SoA buffers. The two common layouts get loops with
// compile-time strides, which the compiler vectorises (de-interleaving packed xyz with permutes; plain
// copies for planar arrays); any other layout takes the general scalar loop.
template <typename T>
RIGSOLVE_KERNEL_INLINE void LoadVec3(const char* base, size_t s, size_t cs, size_t first, int n, T* __restrict x,
                                     T* __restrict y, T* __restrict z) {
  if (n == kB && cs == sizeof(T) && s == 3 * sizeof(T)) {  // packed V x 3
    const T* __restrict p = reinterpret_cast<const T*>(base + first * s);
    for (int v = 0; v < kB; ++v) {
      x[v] = p[3 * v];
      y[v] = p[3 * v + 1];
      z[v] = p[3 * v + 2];
    }
    return;
  }
  if (n == kB && s == sizeof(T)) {  // planar x[], y[], z[]
    const T* __restrict px = reinterpret_cast<const T*>(base + first * s);
    const T* __restrict py = reinterpret_cast<const T*>(base + first * s + cs);
    const T* __restrict pz = reinterpret_cast<const T*>(base + first * s + 2 * cs);
    for (int v = 0; v < kB; ++v) {
      x[v] = px[v];
      y[v] = py[v];
      z[v] = pz[v];
    }
    return;
  }
  for (int v = 0; v < n; ++v) {
    const char* p = base + (first + v) * s;
    x[v] = *reinterpret_cast<const T*>(p);
    y[v] = *reinterpret_cast<const T*>(p + cs);
    z[v] = *reinterpret_cast<const T*>(p + 2 * cs);
  }
  for (int v = n; v < kB; ++v) x[v] = y[v] = z[v] = T(0);
}

template <typename T>
RIGSOLVE_KERNEL_INLINE void StoreVec3(char* base, size_t s, size_t cs, size_t first, int n, const T* __restrict x,
                                      const T* __restrict y, const T* __restrict z) {
  if (n == kB && cs == sizeof(T) && s == 3 * sizeof(T)) {
    T* __restrict p = reinterpret_cast<T*>(base + first * s);
    for (int v = 0; v < kB; ++v) {
      p[3 * v] = x[v];
      p[3 * v + 1] = y[v];
      p[3 * v + 2] = z[v];
    }
    return;
  }
  if (n == kB && s == sizeof(T)) {
    T* __restrict px = reinterpret_cast<T*>(base + first * s);
    T* __restrict py = reinterpret_cast<T*>(base + first * s + cs);
    T* __restrict pz = reinterpret_cast<T*>(base + first * s + 2 * cs);
    for (int v = 0; v < kB; ++v) {
      px[v] = x[v];
      py[v] = y[v];
      pz[v] = z[v];
    }
    return;
  }
  for (int v = 0; v < n; ++v) {
    char* p = base + (first + v) * s;
    *reinterpret_cast<T*>(p) = x[v];
    *reinterpret_cast<T*>(p + cs) = y[v];
    *reinterpret_cast<T*>(p + 2 * cs) = z[v];
  }
}

RIGSOLVE_KERNEL_INLINE uint32_t Clamp(uint16_t j, uint32_t num_joints) { return j < num_joints ? j : num_joints; }

// Rows of palette values as arrays of the unit's native vectors (GCC's vector extension): 16 floats are
// one zmm (AVX-512), two ymm (AVX2) or four xmm (baseline). Native widths matter: a 64-byte vector type
// in an AVX2 unit is lowered piecewise and, under register pressure, element by element.
template <typename T, int kBytes>
struct NativeVector;
template <>
struct NativeVector<float, 16> { typedef float type __attribute__((vector_size(16))); };
template <>
struct NativeVector<float, 32> { typedef float type __attribute__((vector_size(32))); };
template <>
struct NativeVector<float, 64> { typedef float type __attribute__((vector_size(64))); };
template <>
struct NativeVector<double, 16> { typedef double type __attribute__((vector_size(16))); };
template <>
struct NativeVector<double, 32> { typedef double type __attribute__((vector_size(32))); };
template <>
struct NativeVector<double, 64> { typedef double type __attribute__((vector_size(64))); };

template <typename T, int N>
struct Row {
  static constexpr int kMaxLanes = RIGSOLVE_KERNEL_VECTOR_BYTES / static_cast<int>(sizeof(T));
  static constexpr int kLanes = kMaxLanes < N ? kMaxLanes : N;
  static constexpr int kChunks = N / kLanes;
  using V = typename NativeVector<T, kLanes * static_cast<int>(sizeof(T))>::type;
  V v[kChunks];

  static RIGSOLVE_KERNEL_INLINE Row Load(const T* p) {
    Row r;
    for (int c = 0; c < kChunks; ++c) std::memcpy(&r.v[c], p + c * kLanes, sizeof(V));
    return r;
  }
  static RIGSOLVE_KERNEL_INLINE Row Zero() {
    Row r;
    for (int c = 0; c < kChunks; ++c) r.v[c] = V{};
    return r;
  }
  RIGSOLVE_KERNEL_INLINE void Store(T* p) const {
    for (int c = 0; c < kChunks; ++c) std::memcpy(p + c * kLanes, &v[c], sizeof(V));
  }
  // this += w * x
  RIGSOLVE_KERNEL_INLINE void AddScaled(T w, const Row& x) {
    for (int c = 0; c < kChunks; ++c) v[c] += w * x.v[c];
  }
  RIGSOLVE_KERNEL_INLINE Row Scaled(T w) const {
    Row r;
    for (int c = 0; c < kChunks; ++c) r.v[c] = w * v[c];
    return r;
  }
  // Values [0, N/2) to lo and [N/2, N) to hi, from the registers (a round trip through memory, which
  // GCC otherwise takes for a 16-float zmm, costs a store-forwarding stall per row).
  RIGSOLVE_KERNEL_INLINE void StoreHalves(T* lo, T* hi) const {
    if constexpr (kChunks >= 2) {
      for (int c = 0; c < kChunks / 2; ++c) std::memcpy(lo + c * kLanes, &v[c], sizeof(V));
      for (int c = 0; c < kChunks / 2; ++c) std::memcpy(hi + c * kLanes, &v[kChunks / 2 + c], sizeof(V));
    } else {
#if RIGSOLVE_KERNEL_VECTOR_BYTES == 64
      static_assert(std::is_same<T, float>::value && N == 16, "one 512-bit chunk: 16 floats");
      const __m512 x = reinterpret_cast<const __m512&>(v[0]);
      _mm256_storeu_ps(lo, _mm512_castps512_ps256(x));
      _mm256_storeu_ps(hi, _mm512_extractf32x8_ps(x, 1));
#else
      T all[N];
      Store(all);
      std::memcpy(lo, all, sizeof(T) * N / 2);
      std::memcpy(hi, all + N / 2, sizeof(T) * N / 2);
#endif
    }
  }
};

// A block's influences, vertex-major (slot v * K + i): each index clamped to the palette's zero entry
// J and scaled to its linear entry's offset (j · kL; a rigid entry is at 2 j · kL), and each weight.
// Filled once per block in flat loops (vectorised for packed streams), so that the per-vertex loops
// below do one load per offset instead of a load, a compare, a conditional move and a shift per
// influence. Lanes past the range's end get the zero entry and weight 0.
template <int K>
struct alignas(64) Influences {
  uint32_t off[kB * K];
  float w[kB * K];
};

template <typename T, int K>
RIGSOLVE_KERNEL_INLINE void LoadInfluences(const KernelArgs<T>& args, size_t first, int n,
                                           Influences<K>* __restrict inf) {
  const uint32_t nj = args.num_joints;
  if (n == kB && args.idx_s == K * sizeof(uint16_t)) {  // packed V x k indices
    const uint16_t* __restrict src = At<uint16_t>(args.idx, first, args.idx_s);
    for (int t = 0; t < kB * K; ++t) inf->off[t] = Clamp(src[t], nj) * kL;
  } else {
    for (int v = 0; v < n; ++v) {
      const uint16_t* ji = At<uint16_t>(args.idx, first + v, args.idx_s);
      for (int i = 0; i < K; ++i) inf->off[v * K + i] = Clamp(ji[i], nj) * kL;
    }
    for (int t = n * K; t < kB * K; ++t) inf->off[t] = nj * kL;
  }
  if (n == kB && args.wgt_s == K * sizeof(float)) {  // packed V x k weights
    std::memcpy(inf->w, At<float>(args.wgt, first, args.wgt_s), sizeof(inf->w));
  } else {
    for (int v = 0; v < n; ++v) {
      const float* wi = At<float>(args.wgt, first + v, args.wgt_s);
      for (int i = 0; i < K; ++i) inf->w[v * K + i] = wi[i];
    }
    for (int t = n * K; t < kB * K; ++t) inf->w[t] = 0.0f;
  }
}

// Lane v's K palette offsets, read two to a 64-bit load and split by a shift: loads (offsets, weight
// broadcasts, palette rows) take a large share of the per-vertex blend loops (perf, docs/benchmarks.md),
// and the split runs on scalar ALU ports they leave idle. Read once per vertex in SkinRange's blend loop,
// for both the linear and the stretch blend.
template <int K>
RIGSOLVE_KERNEL_INLINE void LaneOffsets(const Influences<K>* __restrict inf, int v, size_t (&o)[K]) {
  constexpr bool big_endian = __BYTE_ORDER__ == __ORDER_BIG_ENDIAN__;  // the first offset is the high half
  const uint32_t* off = inf->off + v * K;
  for (int i = 0; i + 1 < K; i += 2) {
    uint64_t pair;
    std::memcpy(&pair, off + i, sizeof(pair));
    o[i] = static_cast<uint32_t>(big_endian ? pair >> 32 : pair);
    o[i + 1] = static_cast<uint32_t>(big_endian ? pair : pair >> 32);
  }
  if constexpr (K % 2 == 1) o[K - 1] = off[K - 1];
}

// Linear blend of lane v (palette offsets off, from LaneOffsets): out = Σ w_i lin[j_i] (16 values).
template <typename T, int K>
RIGSOLVE_KERNEL_INLINE void BlendLinear(const T* __restrict pal, const Influences<K>* __restrict inf, int v,
                                        const size_t (&off)[K], T* __restrict out) {
  const float* w = inf->w + v * K;
  Row<T, kL> acc = Row<T, kL>::Load(pal + off[0]).Scaled(T(w[0]));
  for (int i = 1; i < K; ++i) acc.AddScaled(T(w[i]), Row<T, kL>::Load(pal + off[i]));
  acc.Store(out);
}

// Lane v of a block: identity stretch, and one influence of weight 1 with the identity motion.
template <typename T, int K>
RIGSOLVE_KERNEL_INLINE void SetIdentityRigid(Block<T, K>* blk, int v) {
  for (int c = 0; c < 8; ++c) blk->str[v][c] = T(0);
  blk->str[v][0] = blk->str[v][4] = blk->s22[v] = T(1);  // S = I
  for (int i = 0; i < K; ++i) {
    for (int c = 0; c < 8; ++c) blk->qs[PartIndex<T>(i, v, c)] = T(0);
    blk->wv[i][v] = T(0);
  }
  blk->qs[PartIndex<T>(0, v, 3)] = T(1);  // real = identity rotation
  blk->wv[0][v] = T(1);
}

// Rigid blend as dqs.h / cor.h do it, in two steps. Here, per vertex (StageRigid): each influence's
// real and dual parts (qs: unweighted, not yet sign-aligned; on the AVX-512 / AVX2 float paths StageRigidParts
// reads them across the block instead, CoR's real parts only) and, unless the palette's stretches are
// all I, the stretch blend Σ w_i S_i; then across the block (StageRigidWeights) each influence's weight
// (wv) and, for an identity-stretch palette, the stretch's scale Σ w_i (in s22, summed in the same
// order as the full blend's diagonal, 0 + w_0 + w_1 ...: the same value). The parts are copied, not
// weighted: AlignRigid folds the weight into the signed weight ± w_i it needs anyway (one multiply per
// influence and 16 lanes, against a broadcast and a multiply per influence and vertex here).
// AlignRigid() then, vectorised across the block, finds the pivot, aligns signs and sums. Rare lanes:
// with all weights zero, the first valid influence's unweighted parts stand in as the pivot (so that
// the result is its rigid motion times the zero stretch, as dqs.h gives), and with no valid influence
// at all (padding lanes too) the result is the identity (for CoR the linear entry too). An index past
// the palette reads the palette's zero entry; with a non-zero weight on it (a caller's error: the
// templates assert) it may be chosen as pivot, which changes only sign choices, or degenerate the blend
// (unspecified values).
template <typename T, int K, bool kIdentityS>
RIGSOLVE_KERNEL_INLINE void StageRigid(const T* __restrict pal, const Influences<K>* __restrict inf,
                                       const size_t (&off)[K], Block<T, K>* __restrict blk, int v) {
  if constexpr (!kIdentityS) {
    const float* w = inf->w + v * K;
    Row<T, 16> acc_s = Row<T, 16>::Zero();
    for (int i = 0; i < K; ++i) acc_s.AddScaled(T(w[i]), Row<T, 16>::Load(pal + 2 * size_t(off[i]) + kS));
    T s[16];
    acc_s.Store(s);
    Row<T, 8>::Load(s).Store(blk->str[v]);
    blk->s22[v] = s[8];
  }
  if constexpr (!kSoAParts<T>) {
    for (int i = 0; i < K; ++i) Row<T, 8>::Load(pal + 2 * size_t(off[i]) + kQ).Store(blk->qs + PartIndex<T>(i, v, 0));
  }
}

// With kDirect (SkinningPalette::direct_rigid_blend(): no sign to align), lane v's rigid blend in one pass:
// Σ w_i times the first 16 values of each rigid entry, the symmetric stretch's 6 values and the real and
// dual parts together (one 512-bit FMA per influence on AVX-512), with the weights as given; for an
// identity-stretch palette the blended s00 is the scale Σ w_i (over valid joints, as the full blend's
// diagonal gives). Degenerate blends (all weights zero, cancelling weights, padding) are redone per lane
// after the transform's first pass (RigidFallback).
template <typename T, int K, bool kIdentityS>
RIGSOLVE_KERNEL_INLINE void BlendRigidDirect(const T* __restrict pal, const Influences<K>* __restrict inf,
                                             const size_t (&off)[K], Block<T, K>* __restrict blk, int v) {
  const float* w = inf->w + v * K;
  Row<T, 16> acc = Row<T, 16>::Load(pal + 2 * off[0]).Scaled(T(w[0]));
  for (int i = 1; i < K; ++i) acc.AddScaled(T(w[i]), Row<T, 16>::Load(pal + 2 * off[i]));
  // The stretch half goes to str either way (unread with an identity stretch, whose scale is value 0).
  acc.StoreHalves(blk->str[v], blk->dq[v]);
  if constexpr (kIdentityS) blk->s22[v] = acc.v[0][0];
}

// CoR with kDirect: the linear rows carry the rotation (BlendLinear blends it), so of the rigid entry only
// the symmetric stretch is blended (one 256-bit FMA per influence on AVX-512), ...
template <typename T, int K>
RIGSOLVE_KERNEL_INLINE void BlendStretchDirect(const T* __restrict pal, const Influences<K>* __restrict inf,
                                               const size_t (&off)[K], Block<T, K>* __restrict blk, int v) {
  const float* w = inf->w + v * K;
  Row<T, 8> acc = Row<T, 8>::Load(pal + 2 * off[0]).Scaled(T(w[0]));
  for (int i = 1; i < K; ++i) acc.AddScaled(T(w[i]), Row<T, 8>::Load(pal + 2 * off[i]));
  acc.Store(blk->str[v]);
}

// ... and with an identity stretch, none: its scale Σ w_i comes from the weights, summed across the block
// in the order of the full blend's diagonal (0 + w_0 + w_1 ...).
template <typename T, int K>
RIGSOLVE_KERNEL_INLINE void ScaleFromWeights(const Influences<K>* __restrict inf, Block<T, K>* __restrict blk) {
  for (int v = 0; v < kB; ++v) {
    T sum = T(0);
    for (int i = 0; i < K; ++i) sum += T(inf->w[v * K + i]);
    blk->s22[v] = sum;
  }
}

#if RIGSOLVE_KERNEL_VECTOR_BYTES == 64
// Values 0-7 of 16 rows (row(l): lane l's row) as 8 vectors of 16 lanes, stored at out + c * kB.
// Two rows to a register, then three rounds of two-source shuffles that keep their inputs (unpack ps,
// unpack pd, 128-bit blocks): 24 shuffles and no register copies for 16 x 8 values, where the
// vectoriser's transpose of lane-major rows takes as many shuffles plus a copy for about every other
// one. Register m holds lanes 8 g + r and 8 g + r + 4 (m = 4 g + r): the order the rounds leave in place.
template <typename RowFn>
RIGSOLVE_KERNEL_INLINE void Transpose16x8(RowFn row, float* __restrict out) {
  __m512 a[8];
#pragma GCC unroll 8
  for (int m = 0; m < 8; ++m) {
    const int l = 8 * (m >> 2) + (m & 3);
    a[m] = _mm512_insertf32x8(_mm512_zextps256_ps512(_mm256_loadu_ps(row(l))), _mm256_loadu_ps(row(l + 4)), 1);
  }
  __m512d u[8];  // u[2 j + h]: unpack lo (h = 0) / hi (h = 1) of registers 2 j, 2 j + 1
#pragma GCC unroll 4
  for (int j = 0; j < 4; ++j) {
    u[2 * j] = _mm512_castps_pd(_mm512_unpacklo_ps(a[2 * j], a[2 * j + 1]));
    u[2 * j + 1] = _mm512_castps_pd(_mm512_unpackhi_ps(a[2 * j], a[2 * j + 1]));
  }
#pragma GCC unroll 2
  for (int h = 0; h < 2; ++h) {
    // Lanes 0-7 (from u[h], u[2 + h]) and 8-15 (u[4 + h], u[6 + h]) of values 2h, 2h+1, 2h+4, 2h+5.
    const __m512 lo0 = _mm512_castpd_ps(_mm512_unpacklo_pd(u[h], u[2 + h]));
    const __m512 hi0 = _mm512_castpd_ps(_mm512_unpackhi_pd(u[h], u[2 + h]));
    const __m512 lo1 = _mm512_castpd_ps(_mm512_unpacklo_pd(u[4 + h], u[6 + h]));
    const __m512 hi1 = _mm512_castpd_ps(_mm512_unpackhi_pd(u[4 + h], u[6 + h]));
    _mm512_store_ps(out + (2 * h) * kB, _mm512_shuffle_f32x4(lo0, lo1, 0x88));
    _mm512_store_ps(out + (2 * h + 4) * kB, _mm512_shuffle_f32x4(lo0, lo1, 0xdd));
    _mm512_store_ps(out + (2 * h + 1) * kB, _mm512_shuffle_f32x4(hi0, hi1, 0x88));
    _mm512_store_ps(out + (2 * h + 5) * kB, _mm512_shuffle_f32x4(hi0, hi1, 0xdd));
  }
}

// Values 0-3 of 16 rows, likewise: four rows to a register (register m's block j holds lane 4 j + m),
// then two rounds (8 shuffles).
template <typename RowFn>
RIGSOLVE_KERNEL_INLINE void Transpose16x4(RowFn row, float* __restrict out) {
  __m512 b[4];
#pragma GCC unroll 4
  for (int m = 0; m < 4; ++m) {
    b[m] = _mm512_zextps128_ps512(_mm_loadu_ps(row(m)));
    b[m] = _mm512_insertf32x4(b[m], _mm_loadu_ps(row(4 + m)), 1);
    b[m] = _mm512_insertf32x4(b[m], _mm_loadu_ps(row(8 + m)), 2);
    b[m] = _mm512_insertf32x4(b[m], _mm_loadu_ps(row(12 + m)), 3);
  }
  const __m512d l0 = _mm512_castps_pd(_mm512_unpacklo_ps(b[0], b[1]));
  const __m512d h0 = _mm512_castps_pd(_mm512_unpackhi_ps(b[0], b[1]));
  const __m512d l1 = _mm512_castps_pd(_mm512_unpacklo_ps(b[2], b[3]));
  const __m512d h1 = _mm512_castps_pd(_mm512_unpackhi_ps(b[2], b[3]));
  _mm512_store_ps(out, _mm512_castpd_ps(_mm512_unpacklo_pd(l0, l1)));
  _mm512_store_ps(out + kB, _mm512_castpd_ps(_mm512_unpackhi_pd(l0, l1)));
  _mm512_store_ps(out + 2 * kB, _mm512_castpd_ps(_mm512_unpacklo_pd(h0, h1)));
  _mm512_store_ps(out + 3 * kB, _mm512_castpd_ps(_mm512_unpackhi_pd(h0, h1)));
}

constexpr int kTransposeLanes = 16;
template <typename RowFn>
RIGSOLVE_KERNEL_INLINE void TransposeRows8(RowFn row, float* __restrict out) { Transpose16x8(row, out); }
template <typename RowFn>
RIGSOLVE_KERNEL_INLINE void TransposeRows4(RowFn row, float* __restrict out) { Transpose16x4(row, out); }
#elif RIGSOLVE_KERNEL_VECTOR_BYTES == 32
// AVX2: 8 lanes. Values 0-3 (lo) and 4-7 (hi) of lanes l and l + 4 go to one ymm register each
// (a load and an insert from memory: the loads do the 128-bit stage), then a 4 x 4 transpose within
// each 128-bit half (8 in-lane shuffles) leaves lanes 0-3 | 4-7 of each value in order: 16 shuffles
// for 8 x 8 values, where a transpose in registers takes 24.
RIGSOLVE_KERNEL_INLINE void Transpose4x4Halves(__m256 a0, __m256 a1, __m256 a2, __m256 a3, float* __restrict out) {
  const __m256 t0 = _mm256_unpacklo_ps(a0, a1), t1 = _mm256_unpackhi_ps(a0, a1);
  const __m256 t2 = _mm256_unpacklo_ps(a2, a3), t3 = _mm256_unpackhi_ps(a2, a3);
  _mm256_store_ps(out, _mm256_shuffle_ps(t0, t2, 0x44));
  _mm256_store_ps(out + kB, _mm256_shuffle_ps(t0, t2, 0xee));
  _mm256_store_ps(out + 2 * kB, _mm256_shuffle_ps(t1, t3, 0x44));
  _mm256_store_ps(out + 3 * kB, _mm256_shuffle_ps(t1, t3, 0xee));
}
template <typename RowFn>
RIGSOLVE_KERNEL_INLINE __m256 TwoRows(RowFn row, int l, int first) {
  return _mm256_insertf128_ps(_mm256_castps128_ps256(_mm_loadu_ps(row(l) + first)), _mm_loadu_ps(row(l + 4) + first), 1);
}
constexpr int kTransposeLanes = 8;
template <typename RowFn>
RIGSOLVE_KERNEL_INLINE void TransposeRows8(RowFn row, float* __restrict out) {
  Transpose4x4Halves(TwoRows(row, 0, 0), TwoRows(row, 1, 0), TwoRows(row, 2, 0), TwoRows(row, 3, 0), out);
  Transpose4x4Halves(TwoRows(row, 0, 4), TwoRows(row, 1, 4), TwoRows(row, 2, 4), TwoRows(row, 3, 4), out + 4 * kB);
}
template <typename RowFn>
RIGSOLVE_KERNEL_INLINE void TransposeRows4(RowFn row, float* __restrict out) {
  Transpose4x4Halves(TwoRows(row, 0, 0), TwoRows(row, 1, 0), TwoRows(row, 2, 0), TwoRows(row, 3, 0), out);
}
#endif

// Where kSoAParts: the block's rigid parts, component-major, read straight from the palette
// (StageRigid then copies none) ...
template <typename T, int kMethod, int K>
RIGSOLVE_KERNEL_INLINE void StageRigidParts(const T* __restrict pal, const Influences<K>* __restrict inf,
                                            Block<T, K>* __restrict blk) {
#if RIGSOLVE_KERNEL_VECTOR_BYTES >= 32
  if constexpr (kSoAParts<T>) {
    for (int v0 = 0; v0 < kB; v0 += kTransposeLanes) {
#pragma GCC unroll 8
      for (int i = 0; i < K; ++i) {
        const uint32_t* off = inf->off + v0 * K + i;
        const auto row = [&](int l) { return pal + 2 * size_t(off[l * K]) + kQ; };
        if constexpr (kMethod == kCor) {
          TransposeRows4(row, blk->qs + (i * 8) * kB + v0);  // CoR uses the real parts only
        } else {
          TransposeRows8(row, blk->qs + (i * 8) * kB + v0);
        }
      }
    }
  }
#else
  (void)pal, (void)inf, (void)blk;
#endif
}

// ... and the blended linear entries' 12 values, component-major.
template <typename T, int K>
RIGSOLVE_KERNEL_INLINE void TransposeLinear(Block<T, K>* __restrict blk) {
#if RIGSOLVE_KERNEL_VECTOR_BYTES >= 32
  if constexpr (kSoAParts<T>) {
    for (int v0 = 0; v0 < kB; v0 += kTransposeLanes) {
      TransposeRows8([&](int l) { return blk->lin[v0 + l]; }, &blk->lins[0][v0]);
      TransposeRows4([&](int l) { return blk->lin[v0 + l] + 8; }, &blk->lins[8][v0]);
    }
  }
#else
  (void)blk;
#endif
}

// ... and, with kDirect, the blended real and dual parts (dq) into qs's slot 0, component-major (CoR: the
// real parts only, which the linear rows carry in their last 4 values).
template <typename T, int kMethod, int K>
RIGSOLVE_KERNEL_INLINE void TransposeBlendedParts(Block<T, K>* __restrict blk) {
#if RIGSOLVE_KERNEL_VECTOR_BYTES >= 32
  if constexpr (kSoAParts<T>) {
    for (int v0 = 0; v0 < kB; v0 += kTransposeLanes) {
      if constexpr (kMethod == kCor) {
        TransposeRows4([&](int l) { return blk->lin[v0 + l] + 12; }, blk->qs + v0);
      } else {
        TransposeRows8([&](int l) { return blk->dq[v0 + l]; }, blk->qs + v0);
      }
    }
  }
#else
  (void)blk;
#endif
}

// A weight's bits without the sign: zero exactly for +0 and -0 (how both rigid blends tell an all-zero
// lane, so that they agree on which lanes take the stand-in pivot).
RIGSOLVE_KERNEL_INLINE uint32_t MagnitudeBits(float w) {
  uint32_t bits;
  std::memcpy(&bits, &w, sizeof(bits));
  return bits & 0x7fffffffu;
}

template <typename T, int kMethod, int K, bool kIdentityS>
RIGSOLVE_KERNEL_INLINE void StageRigidWeights(uint32_t nj, const Influences<K>* __restrict inf,
                                              Block<T, K>* __restrict blk) {
  int zero_lanes = 0;
  for (int v = 0; v < kB; ++v) {
    T sum = T(0);
    uint32_t any = 0;
    for (int i = 0; i < K; ++i) {
      const float wf = inf->w[v * K + i];
      any |= MagnitudeBits(wf);
      blk->wv[i][v] = T(wf);
      sum += T(wf);
    }
    if constexpr (kIdentityS) blk->s22[v] = sum;
    zero_lanes += any == 0;
  }
  if (zero_lanes == 0) return;
  for (int v = 0; v < kB; ++v) {
    bool all_zero = true;
    for (int i = 0; i < K; ++i) all_zero = all_zero && blk->wv[i][v] == T(0);
    if (!all_zero) continue;
    int first = 0;
    while (first < K && !(inf->off[v * K + first] < nj * kL)) ++first;
    if (first == K) {
      SetIdentityRigid(blk, v);
      if constexpr (kMethod == kCor) {
        for (int c = 0; c < kL; ++c) blk->lin[v][c] = T(0);
        blk->lin[v][0] = blk->lin[v][5] = blk->lin[v][10] = T(1);
      }
    } else {
      blk->wv[first][v] = T(1);
    }
  }
}
// A lane's blended real (x y z w) and dual (dx dy dz dw) parts.
template <typename T>
struct Qd {
  T x, y, z, w, dx, dy, dz, dw;
};

template <typename T>
RIGSOLVE_KERNEL_INLINE bool Degenerate(const Qd<T>& q) {
  return !(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w > T(1e-16));
}

// Lane v's pivot (first influence of largest weight: strict > keeps the first), then Σ ± w_i q_i with −
// where q_i · q_pivot < 0 (unweighted real parts, as dqs.h), and, with kFallback, where the blend's real
// part is (near) zero (Degenerate), the pivot's own parts, as dqs.h and cor.h do. Without kFallback the
// pivot's dual part and the selects drop out: the transform loop flags degenerate lanes instead.
template <typename T, int K, bool kFallback>
RIGSOLVE_KERNEL_INLINE Qd<T> AlignRigid(const Block<T, K>* __restrict blk, int v) {
  constexpr int kPivotValues = kFallback ? 8 : 4;
  // Each staged value is read once, into q (the vectoriser groups one read per value cleanly).
  T q[K][8];
  T w[K];
#pragma GCC unroll 8
  for (int i = 0; i < K; ++i) {
    w[i] = blk->wv[i][v];
#pragma GCC unroll 8
    for (int c = 0; c < 8; ++c) q[i][c] = blk->qs[PartIndex<T>(i, v, c)];
  }
  T wb = w[0];
  T p[8];
#pragma GCC unroll 8
  for (int c = 0; c < kPivotValues; ++c) p[c] = q[0][c];
#pragma GCC unroll 8
  for (int i = 1; i < K; ++i) {
    const bool better = w[i] > wb;
    wb = better ? w[i] : wb;
#pragma GCC unroll 8
    for (int c = 0; c < kPivotValues; ++c) p[c] = better ? q[i][c] : p[c];
  }
  T a[8] = {T(0), T(0), T(0), T(0), T(0), T(0), T(0), T(0)};
#pragma GCC unroll 8
  for (int i = 0; i < K; ++i) {
    const T d = p[0] * q[i][0] + p[1] * q[i][1] + p[2] * q[i][2] + p[3] * q[i][3];
    const T sw = d < T(0) ? -w[i] : w[i];  // a vector blend here: this loop runs across lanes
#pragma GCC unroll 8
    for (int c = 0; c < 8; ++c) a[c] += sw * q[i][c];
  }
  const Qd<T> blend = {a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7]};
  if constexpr (!kFallback) {
    return blend;
  } else {
    return Degenerate(blend) ? Qd<T>{p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7]} : blend;
  }
}

// With kDirect: lane v's blended parts, from qs's slot 0 (component-major) or dq (lane-major).
template <typename T, int kMethod, int K>
RIGSOLVE_KERNEL_INLINE Qd<T> BlendedParts(const Block<T, K>* __restrict blk, int v) {
  if constexpr (kSoAParts<T> && kMethod == kCor) {  // CoR uses the real part only (TransposeBlendedParts)
    const T* q = blk->qs;
    return {q[v], q[kB + v], q[2 * kB + v], q[3 * kB + v], T(0), T(0), T(0), T(0)};
  } else if constexpr (kSoAParts<T>) {
    const T* q = blk->qs;
    return {q[v], q[kB + v], q[2 * kB + v], q[3 * kB + v], q[4 * kB + v], q[5 * kB + v], q[6 * kB + v], q[7 * kB + v]};
  } else if constexpr (kMethod == kCor) {  // the linear row's last 4 values (see TransposeBlendedParts)
    const T* q = blk->lin[v] + 12;
    return {q[0], q[1], q[2], q[3], T(0), T(0), T(0), T(0)};
  } else {
    const T* q = blk->dq[v];
    return {q[0], q[1], q[2], q[3], q[4], q[5], q[6], q[7]};
  }
}

// With kDirect, a lane whose direct blend is degenerate, redone as StageRigidWeights and
// AlignRigid<kFallback> do it: all weights zero -> the first valid influence with weight 1 (its rigid
// motion times the zero stretch already blended), no valid influence -> the identity (stretch, and for
// CoR the linear entry, reset here too), else the pivot-aligned blend and, where that is degenerate,
// the pivot's own parts. Scalar: such lanes are rare (and padding lanes, at most one block per range).
template <typename T, int kMethod, int K>
Qd<T> RigidFallback(const T* __restrict pal, const Influences<K>* __restrict inf, uint32_t nj,
                    Block<T, K>* __restrict blk, int v) {
  T w[K];
  uint32_t any = 0;
  for (int i = 0; i < K; ++i) {
    any |= MagnitudeBits(inf->w[v * K + i]);
    w[i] = T(inf->w[v * K + i]);
  }
  const uint32_t* off = inf->off + v * K;
  if (any == 0) {
    int first = 0;
    while (first < K && !(off[first] < nj * kL)) ++first;
    if (first == K) {
      for (int c = 0; c < 8; ++c) blk->str[v][c] = T(0);
      blk->str[v][0] = blk->str[v][3] = blk->str[v][5] = blk->s22[v] = T(1);  // I, symmetric form
      if constexpr (kMethod == kCor) {
        for (int c = 0; c < kL; ++c) blk->lin[v][c] = T(0);
        blk->lin[v][0] = blk->lin[v][5] = blk->lin[v][10] = T(1);
        if constexpr (kSoAParts<T>) {
          for (int c = 0; c < 12; ++c) blk->lins[c][v] = blk->lin[v][c];
        }
      }
      return {T(0), T(0), T(0), T(1), T(0), T(0), T(0), T(0)};
    }
    w[first] = T(1);
  }
  const T* q[K];
  for (int i = 0; i < K; ++i) q[i] = pal + 2 * size_t(off[i]) + kQ;
  int pivot = 0;
  for (int i = 1; i < K; ++i) pivot = w[i] > w[pivot] ? i : pivot;
  const T* p = q[pivot];
  T a[8] = {T(0), T(0), T(0), T(0), T(0), T(0), T(0), T(0)};
  for (int i = 0; i < K; ++i) {
    const T d = p[0] * q[i][0] + p[1] * q[i][1] + p[2] * q[i][2] + p[3] * q[i][3];
    const T sw = d < T(0) ? -w[i] : w[i];
    for (int c = 0; c < 8; ++c) a[c] += sw * q[i][c];
  }
  const Qd<T> blend = {a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7]};
  return Degenerate(blend) ? Qd<T>{p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7]} : blend;
}

// An affine map per lane: A row-major, b.
template <typename T>
struct Affine {
  T a00, a01, a02, a10, a11, a12, a20, a21, a22, b0, b1, b2;
};

// The block's linear staging rows hold 16 values of which a method uses 12. GCC 12 vectorises reads of such rows with a scalar epilogue ("data access with gaps"), which
// here would run a quarter to a half of each block in scalar code. Reading the unused values too, and
// adding them times zero (finite values: blended palette entries), removes the gaps.
template <typename T>
RIGSOLVE_KERNEL_INLINE T ZeroPadding(const T* row, int first) {
  T z = T(0);
  for (int c = first; c < 16; ++c) z += row[c];
  return T(0) * z;
}

template <typename T, typename B>
RIGSOLVE_KERNEL_INLINE Affine<T> LinearEntry(const B* __restrict blk, int v) {
  if constexpr (kSoAParts<T>) {
    const auto& m = blk->lins;
    return {m[0][v], m[1][v], m[2][v], m[4][v], m[5][v], m[6][v], m[8][v], m[9][v], m[10][v], m[3][v], m[7][v], m[11][v]};
  } else {
    const T* m = blk->lin[v];
    return {m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10], m[3] + ZeroPadding(m, 12), m[7], m[11]};
  }
}

// The nine products 2 q_a q_b / |q|² that R(q) is made of, as 12 multiplies (x, y, z scaled first)
// rather than 18; shared by both R S forms below, so that they keep giving the same values.
template <typename T>
RIGSOLVE_KERNEL_INLINE void QuaternionProducts(T x, T y, T z, T w, T inv, T* xx, T* yy, T* zz, T* xy, T* xz, T* yz,
                                               T* wx, T* wy, T* wz) {
  const T t2 = T(2) * inv;
  const T x2 = x * t2, y2 = y * t2, z2 = z * t2;
  *xx = x * x2, *yy = y * y2, *zz = z * z2;
  *xy = x * y2, *xz = x * z2, *yz = y * z2;
  *wx = w * x2, *wy = w * y2, *wz = w * z2;
}

// R(q) for a quaternion (x y z w) of squared norm 1 / inv, times the stretch S (row-major 3x3):
// the linear part R S.
template <typename T>
RIGSOLVE_KERNEL_INLINE void RotationTimesStretch(T x, T y, T z, T w, T inv, const T* s, T s22, Affine<T>* a) {
  T xx, yy, zz, xy, xz, yz, wx, wy, wz;
  QuaternionProducts(x, y, z, w, inv, &xx, &yy, &zz, &xy, &xz, &yz, &wx, &wy, &wz);
  const T r00 = T(1) - (yy + zz), r01 = xy - wz, r02 = xz + wy;
  const T r10 = xy + wz, r11 = T(1) - (xx + zz), r12 = yz - wx;
  const T r20 = xz - wy, r21 = yz + wx, r22 = T(1) - (xx + yy);
  const T s00 = s[0], s01 = s[1], s02 = s[2], s10 = s[3], s11 = s[4], s12 = s[5], s20 = s[6], s21 = s[7];
  a->a00 = r00 * s00 + r01 * s10 + r02 * s20;
  a->a01 = r00 * s01 + r01 * s11 + r02 * s21;
  a->a02 = r00 * s02 + r01 * s12 + r02 * s22;
  a->a10 = r10 * s00 + r11 * s10 + r12 * s20;
  a->a11 = r10 * s01 + r11 * s11 + r12 * s21;
  a->a12 = r10 * s02 + r11 * s12 + r12 * s22;
  a->a20 = r20 * s00 + r21 * s10 + r22 * s20;
  a->a21 = r20 * s01 + r21 * s11 + r22 * s21;
  a->a22 = r20 * s02 + r21 * s12 + r22 * s22;
}

// R(q) times the stretch (Σ w_i) I of an identity-stretch palette: each entry of R scaled by s (what
// RotationTimesStretch gives for S = s I, up to the sign of zero).
template <typename T>
RIGSOLVE_KERNEL_INLINE void RotationTimesScale(T x, T y, T z, T w, T inv, T s, Affine<T>* a) {
  T xx, yy, zz, xy, xz, yz, wx, wy, wz;
  QuaternionProducts(x, y, z, w, inv, &xx, &yy, &zz, &xy, &xz, &yz, &wx, &wy, &wz);
  a->a00 = (T(1) - (yy + zz)) * s, a->a01 = (xy - wz) * s, a->a02 = (xz + wy) * s;
  a->a10 = (xy + wz) * s, a->a11 = (T(1) - (xx + zz)) * s, a->a12 = (yz - wx) * s;
  a->a20 = (xz - wy) * s, a->a21 = (yz + wx) * s, a->a22 = (T(1) - (xx + yy)) * s;
}

// R(q) S from the blended stretch (str, s22), or from its scale alone (s22) for an identity-stretch palette.
template <typename T, bool kIdentityS>
RIGSOLVE_KERNEL_INLINE void RotationTimesBlendedStretch(T x, T y, T z, T w, T inv, const T* str, T s22, Affine<T>* a) {
  if constexpr (kIdentityS) {
    RotationTimesScale(x, y, z, w, inv, s22, a);
  } else {
    RotationTimesStretch(x, y, z, w, inv, str, s22, a);
  }
}

// DQS: the blended real and dual parts e and stretch str -> A = R(q) S, b = 2 vec(dual conj(real)) / |real|².
// The blend step guarantees |real|² > 1e-16 (padding lanes hold the identity).
template <typename T, bool kIdentityS>
RIGSOLVE_KERNEL_INLINE Affine<T> FromDqsEntry(const Qd<T>& e, const T* str, T s22) {
  const T x = e.x, y = e.y, z = e.z, w = e.w;
  const T inv = T(1) / (x * x + y * y + z * z + w * w);
  Affine<T> a;
  RotationTimesBlendedStretch<T, kIdentityS>(x, y, z, w, inv, str, s22, &a);
  const T dx = e.dx, dy = e.dy, dz = e.dz, dw = e.dw;
  // vec(d conj(r)) = r.w d.v − d.w r.v − d.v × r.v
  const T t2 = T(2) * inv;
  a.b0 = (w * dx - dw * x - (dy * z - dz * y)) * t2;
  a.b1 = (w * dy - dw * y - (dz * x - dx * z)) * t2;
  a.b2 = (w * dz - dw * z - (dx * y - dy * x)) * t2;
  return a;
}

// CoR: v' = R(q) S (v − p*) + M p*, i.e. A = R S, b = M p* − A p*.
template <typename T, bool kIdentityS>
RIGSOLVE_KERNEL_INLINE Affine<T> FromCorEntries(const Qd<T>& e, const T* str, T s22, const Affine<T>& m, T cx,
                                                T cy, T cz) {
  const T x = e.x, y = e.y, z = e.z, w = e.w;
  const T inv = T(1) / (x * x + y * y + z * z + w * w);
  Affine<T> a;
  RotationTimesBlendedStretch<T, kIdentityS>(x, y, z, w, inv, str, s22, &a);
  // The dual part is not used; in lane-major staging 0 × it keeps the rows free of gaps (see ZeroPadding).
  T gap = T(0);
  if constexpr (!kSoAParts<T>) gap = T(0) * ((e.dx + e.dy) + (e.dz + e.dw));
  const T mx = m.a00 * cx + m.a01 * cy + m.a02 * cz + (m.b0 + gap);
  const T my = m.a10 * cx + m.a11 * cy + m.a12 * cz + m.b1;
  const T mz = m.a20 * cx + m.a21 * cy + m.a22 * cz + m.b2;
  a.b0 = mx - (a.a00 * cx + a.a01 * cy + a.a02 * cz);
  a.b1 = my - (a.a10 * cx + a.a11 * cy + a.a12 * cz);
  a.b2 = mz - (a.a20 * cx + a.a21 * cy + a.a22 * cz);
  return a;
}

template <typename T>
RIGSOLVE_KERNEL_INLINE Affine<T> Mix(const Affine<T>& l, const Affine<T>& d, T alpha) {
  const T u = T(1) - alpha;
  return {u * l.a00 + alpha * d.a00, u * l.a01 + alpha * d.a01, u * l.a02 + alpha * d.a02,
          u * l.a10 + alpha * d.a10, u * l.a11 + alpha * d.a11, u * l.a12 + alpha * d.a12,
          u * l.a20 + alpha * d.a20, u * l.a21 + alpha * d.a21, u * l.a22 + alpha * d.a22,
          u * l.b0 + alpha * d.b0,   u * l.b1 + alpha * d.b1,   u * l.b2 + alpha * d.b2};
}

template <typename T, typename B>
RIGSOLVE_KERNEL_INLINE void StoreAffine(const Affine<T>& a, B* __restrict blk, int v) {
  blk->aff[0][v] = a.a00; blk->aff[1][v] = a.a01; blk->aff[2][v] = a.a02;
  blk->aff[3][v] = a.a10; blk->aff[4][v] = a.a11; blk->aff[5][v] = a.a12;
  blk->aff[6][v] = a.a20; blk->aff[7][v] = a.a21; blk->aff[8][v] = a.a22;
  blk->aff[9][v] = a.b0; blk->aff[10][v] = a.b1; blk->aff[11][v] = a.b2;
}
template <typename B>
RIGSOLVE_KERNEL_INLINE auto LoadAffine(const B* __restrict blk, int v) {
  using T = typename std::remove_cv<typename std::remove_reference<decltype(blk->aff[0][0])>::type>::type;
  return Affine<T>{blk->aff[0][v], blk->aff[1][v], blk->aff[2][v], blk->aff[3][v], blk->aff[4][v], blk->aff[5][v],
                   blk->aff[6][v], blk->aff[7][v], blk->aff[8][v], blk->aff[9][v], blk->aff[10][v], blk->aff[11][v]};
}

// Applies A|b to lane v's position, and A's cofactor to its normal (renormalised, sign-corrected where
// det A < 0; the input normal where the cofactor image vanishes), as vertex_transform.h's ApplyNormal.
// kScaledRotation: A = s R (R a rotation, s a scalar: DQS and CoR on an identity-stretch palette), whose
// cofactor s² R, sign-corrected by sign(det A) = sign(s), maps n to the direction of A n itself: the
// normal is A n renormalised, the same direction up to rounding: 9 multiply-adds where the cofactor
// takes 27 operations to build, 9 to apply and 3 more for det A. Its image's squared norm is
// s⁴ |n|² = |A n|⁴ / |n|², which keeps the cofactor form's threshold.
template <typename T, bool kNormals, bool kScaledRotation = false, typename B>
RIGSOLVE_KERNEL_INLINE void Apply(const Affine<T>& a, B* __restrict blk, int v) {
  const T x = blk->px[v], y = blk->py[v], z = blk->pz[v];
  blk->ox[v] = a.a00 * x + a.a01 * y + a.a02 * z + a.b0;
  blk->oy[v] = a.a10 * x + a.a11 * y + a.a12 * z + a.b1;
  blk->oz[v] = a.a20 * x + a.a21 * y + a.a22 * z + a.b2;
  if constexpr (kNormals && kScaledRotation) {
    const T inx = blk->nx[v], iny = blk->ny[v], inz = blk->nz[v];
    const T mx = a.a00 * inx + a.a01 * iny + a.a02 * inz;
    const T my = a.a10 * inx + a.a11 * iny + a.a12 * inz;
    const T mz = a.a20 * inx + a.a21 * iny + a.a22 * inz;
    const T n2 = mx * mx + my * my + mz * mz;
    const bool ok = n2 * n2 > T(1e-30) * (inx * inx + iny * iny + inz * inz);
    const T s = Rsqrt(ok ? n2 : T(1));
    blk->onx[v] = ok ? mx * s : inx;
    blk->ony[v] = ok ? my * s : iny;
    blk->onz[v] = ok ? mz * s : inz;
  } else if constexpr (kNormals) {
    // Columns c0, c1, c2 of A; cofactor columns c1×c2, c2×c0, c0×c1.
    const T k00 = a.a11 * a.a22 - a.a21 * a.a12, k10 = a.a21 * a.a02 - a.a01 * a.a22,
            k20 = a.a01 * a.a12 - a.a11 * a.a02;
    const T k01 = a.a12 * a.a20 - a.a22 * a.a10, k11 = a.a22 * a.a00 - a.a02 * a.a20,
            k21 = a.a02 * a.a10 - a.a12 * a.a00;
    const T k02 = a.a10 * a.a21 - a.a20 * a.a11, k12 = a.a20 * a.a01 - a.a00 * a.a21,
            k22 = a.a00 * a.a11 - a.a10 * a.a01;
    const T inx = blk->nx[v], iny = blk->ny[v], inz = blk->nz[v];
    const T mx = k00 * inx + k01 * iny + k02 * inz;
    const T my = k10 * inx + k11 * iny + k12 * inz;
    const T mz = k20 * inx + k21 * iny + k22 * inz;
    const T n2 = mx * mx + my * my + mz * mz;
    // det A = c0 · (c1 × c2); a mirroring map flips the cofactor image, as ApplyNormal corrects.
    const T det = a.a00 * k00 + a.a10 * k10 + a.a20 * k20;
    const bool ok = n2 > T(1e-30);
    const T s = (det < T(0) ? T(-1) : T(1)) * Rsqrt(ok ? n2 : T(1));
    blk->onx[v] = ok ? mx * s : inx;
    blk->ony[v] = ok ? my * s : iny;
    blk->onz[v] = ok ? mz * s : inz;
  }
}

// Step 3 for one block: blended entries -> affine map -> positions and normals, vectorised across the
// block's lanes. Its own (not inlined) function, so that the loop keeps its constant trip count: inlined
// into Skin(), GCC 12 lost it and added epilogue and scalar copies of the loop.
template <typename T, int kMethod, bool kNormals, int K, bool kIdentityS, bool kDirect, int KI>
__attribute__((noinline)) void TransformBlock(Block<T, K>* __restrict blk, const T* __restrict pal,
                                              const Influences<KI>* __restrict inf, uint32_t nj) {
  if constexpr (kMethod == kLbs) {
    (void)pal, (void)inf, (void)nj;
    for (int v = 0; v < kB; ++v) Apply<T, kNormals>(LinearEntry<T>(blk, v), blk, v);
  } else {
    // Two passes: the maps, then their application. One pass holds more values than there are vector
    // registers (K x 8 staged parts, the stretch, positions, normals) and spills.
    const auto map = [blk](int v, const Qd<T>& qd) RIGSOLVE_KERNEL_INLINE_LAMBDA {
      // The blended stretch, row-major s00 .. s21 and s22 (kDirect: from its symmetric form).
      const T* u = blk->str[v];
      T s22 = blk->s22[v];
      T sym[8];
      const T* str = u;
      if constexpr (kDirect && !kIdentityS) {
        sym[0] = u[0], sym[1] = u[1], sym[2] = u[2], sym[3] = u[1], sym[4] = u[3], sym[5] = u[4];
        sym[6] = u[2], sym[7] = u[4];
        s22 = u[5] + (u[6] + u[7]);  // the row's two zeros, read so that the rows have no gaps (ZeroPadding)
        str = sym;
      }
      Affine<T> a;
      if constexpr (kMethod == kDqs) {
        a = FromDqsEntry<T, kIdentityS>(qd, str, s22);
      } else if constexpr (kMethod == kCor) {
        a = FromCorEntries<T, kIdentityS>(qd, str, s22, LinearEntry<T>(blk, v), blk->cx[v], blk->cy[v], blk->cz[v]);
      } else {
        a = Mix(LinearEntry<T>(blk, v), FromDqsEntry<T, kIdentityS>(qd, str, s22), blk->al[v]);
      }
      StoreAffine(a, blk, v);
    };
    // Lanes whose blend degenerates (weights of opposite-signed, cancelling motions) are rare: the
    // vectorised loop only flags them, and a block with one is mapped again with the fallback, which
    // gives the other lanes the same blend bit for bit.
    int degenerate = 0;
    if constexpr (kDirect) {
      for (int v = 0; v < kB; ++v) {
        const Qd<T> qd = BlendedParts<T, kMethod, K>(blk, v);
        degenerate |= Degenerate(qd);
        map(v, qd);
      }
      if (degenerate) {
        for (int v = 0; v < kB; ++v) {
          if (Degenerate(BlendedParts<T, kMethod, K>(blk, v))) map(v, RigidFallback<T, kMethod, K>(pal, inf, nj, blk, v));
        }
      }
    } else {
      (void)pal, (void)inf, (void)nj;
      for (int v = 0; v < kB; ++v) {
        const Qd<T> qd = AlignRigid<T, K, false>(blk, v);
        degenerate |= Degenerate(qd);
        map(v, qd);
      }
      if (degenerate) {
        for (int v = 0; v < kB; ++v) map(v, AlignRigid<T, K, true>(blk, v));
      }
    }
    for (int v = 0; v < kB; ++v) Apply<T, kNormals, kIdentityS && kMethod != kBlend>(LoadAffine(blk, v), blk, v);
  }
}

// Software prefetch of the streams a block reads and writes, kPrefetchBlocks blocks (128 vertices)
// ahead. The hardware prefetchers follow the input streams by themselves; what they do not hide is the
// read-for-ownership of each output line when it is first written. With both prefetched, LBS on 1M
// vertices (72 MB of streams) reaches 0.86 of the triad's bound (docs/benchmarks.md); inputs or outputs
// alone, longer distances and prefetchnta were no better or slower.
constexpr int kPrefetchBlocks = 4;

RIGSOLVE_KERNEL_INLINE void PrefetchSpan(const char* p, size_t bytes, bool write) {
  for (size_t o = 0; o < bytes; o += 64) {
    if (write) {
      __builtin_prefetch(p + o, 1, 3);
    } else {
      __builtin_prefetch(p + o, 0, 3);
    }
  }
}

// kB vertices of a 3-vector stream from vertex v: one span where a vertex's components lie within its
// stride (packed, interleaved), else one per component array (planar).
RIGSOLVE_KERNEL_INLINE void PrefetchVec3(const char* base, size_t s, size_t cs, size_t v, bool write) {
  if (3 * cs <= s) {
    PrefetchSpan(base + v * s, kB * s, write);
  } else {
    for (int c = 0; c < 3; ++c) PrefetchSpan(base + v * s + c * cs, kB * s, write);
  }
}

template <typename T, int kMethod, bool kNormals>
RIGSOLVE_KERNEL_INLINE void Prefetch(const KernelArgs<T>& args, size_t v) {
  PrefetchVec3(args.pos, args.pos_s, args.pos_c, v, false);
  if constexpr (kNormals) PrefetchVec3(args.nrm, args.nrm_s, args.nrm_c, v, false);
  if constexpr (kMethod == kCor) PrefetchVec3(args.cen, args.cen_s, args.cen_c, v, false);
  if constexpr (kMethod == kBlend) PrefetchSpan(args.alpha + v * args.alpha_s, kB * args.alpha_s, false);
  PrefetchSpan(args.idx + v * args.idx_s, kB * args.idx_s, false);
  PrefetchSpan(args.wgt + v * args.wgt_s, kB * args.wgt_s, false);
  PrefetchVec3(args.opos, args.opos_s, args.opos_c, v, true);
  if constexpr (kNormals) PrefetchVec3(args.onrm, args.onrm_s, args.onrm_c, v, true);
}

template <typename T, int kMethod, bool kNormals, int K, bool kIdentityS, bool kDirect>
void SkinRange(const KernelArgs<T>& args) {
  Block<T, kMethod == kLbs ? 1 : K> blk;
  Influences<K> inf;
  const uint32_t nj = args.num_joints;
  for (size_t first = args.begin; first < args.end; first += kB) {
    const int n = args.end - first < size_t(kB) ? static_cast<int>(args.end - first) : kB;
    // 0. Prefetch the block kPrefetchBlocks ahead, inputs and outputs.
    if (first + (kPrefetchBlocks + 1) * kB <= args.end) Prefetch<T, kMethod, kNormals>(args, first + kPrefetchBlocks * kB);
    // 1. Load.
    LoadVec3<T>(args.pos, args.pos_s, args.pos_c, first, n, blk.px, blk.py, blk.pz);
    if constexpr (kNormals) LoadVec3<T>(args.nrm, args.nrm_s, args.nrm_c, first, n, blk.nx, blk.ny, blk.nz);
    if constexpr (kMethod == kCor) LoadVec3<T>(args.cen, args.cen_s, args.cen_c, first, n, blk.cx, blk.cy, blk.cz);
    if constexpr (kMethod == kBlend) {
      for (int v = 0; v < n; ++v) blk.al[v] = T(*At<float>(args.alpha, first + v, args.alpha_s));
      for (int v = n; v < kB; ++v) blk.al[v] = T(0);
    }
    // 2. Blend.
    LoadInfluences<T, K>(args, first, n, &inf);
    for (int v = 0; v < kB; ++v) {
      size_t off[K];
      LaneOffsets(&inf, v, off);
      if constexpr (kMethod != kDqs) BlendLinear<T, K>(args.linear, &inf, v, off, blk.lin[v]);
      if constexpr (kDirect && kMethod == kCor) {
        if constexpr (!kIdentityS) BlendStretchDirect<T, K>(args.rigid, &inf, off, &blk, v);
      } else if constexpr (kDirect) {
        BlendRigidDirect<T, K, kIdentityS>(args.rigid, &inf, off, &blk, v);
      } else if constexpr (kMethod != kLbs) {
        StageRigid<T, K, kIdentityS>(args.rigid, &inf, off, &blk, v);
      }
    }
    if constexpr (kDirect) {
      TransposeBlendedParts<T, kMethod, K>(&blk);
      if constexpr (kMethod == kCor && kIdentityS) ScaleFromWeights<T, K>(&inf, &blk);
    } else if constexpr (kMethod != kLbs) {
      StageRigidParts<T, kMethod, K>(args.rigid, &inf, &blk);
      StageRigidWeights<T, kMethod, K, kIdentityS>(nj, &inf, &blk);  // may reset lin rows (CoR)
    }
    if constexpr (kMethod != kDqs) TransposeLinear(&blk);
    // 3. Transform, vectorised across the block's vertices.
    TransformBlock<T, kMethod, kNormals, (kMethod == kLbs ? 1 : K), kIdentityS, kDirect, K>(&blk, args.rigid, &inf, nj);
    // 4. Store.
    StoreVec3<T>(args.opos, args.opos_s, args.opos_c, first, n, blk.ox, blk.oy, blk.oz);
    if constexpr (kNormals) StoreVec3<T>(args.onrm, args.onrm_s, args.onrm_c, first, n, blk.onx, blk.ony, blk.onz);
  }
}

// The kernel of a table entry: DQS, CoR and blend take the identity-stretch variant when the palette
// allows it (one branch per call).
// Float kernels also take the direct rigid blend where the palette allows it (direct_rigid_blend(): no
// sign to align); double, the precise path rather than the fast one, keeps the aligned blend only.
template <typename T, int kMethod, bool kNormals, int K>
void Skin(const KernelArgs<T>& args) {
  if constexpr (kMethod != kLbs) {
    if constexpr (std::is_same<T, float>::value) {
      if (args.direct_rigid_blend) {
        if (args.identity_stretch) {
          SkinRange<T, kMethod, kNormals, K, true, true>(args);
        } else {
          SkinRange<T, kMethod, kNormals, K, false, true>(args);
        }
        return;
      }
    }
    if (args.identity_stretch) {
      SkinRange<T, kMethod, kNormals, K, true, false>(args);
      return;
    }
  }
  SkinRange<T, kMethod, kNormals, K, false, false>(args);
}

template <typename T, int kMethod, bool kNormals>
constexpr void FillK(KernelFn<T> (&row)[kKernelMaxK]) {
  row[0] = &Skin<T, kMethod, kNormals, 1>;
  row[1] = &Skin<T, kMethod, kNormals, 2>;
  row[2] = &Skin<T, kMethod, kNormals, 3>;
  row[3] = &Skin<T, kMethod, kNormals, 4>;
  row[4] = &Skin<T, kMethod, kNormals, 5>;
  row[5] = &Skin<T, kMethod, kNormals, 6>;
  row[6] = &Skin<T, kMethod, kNormals, 7>;
  row[7] = &Skin<T, kMethod, kNormals, 8>;
}

constexpr MethodKernels MakeTable() {
  MethodKernels t{};
  FillK<float, RIGSOLVE_KERNEL_METHOD, false>(t.f[0]);
  FillK<float, RIGSOLVE_KERNEL_METHOD, true>(t.f[1]);
  FillK<double, RIGSOLVE_KERNEL_METHOD, false>(t.d[0]);
  FillK<double, RIGSOLVE_KERNEL_METHOD, true>(t.d[1]);
  return t;
}

}  // namespace

extern const MethodKernels RIGSOLVE_KERNEL_TABLE;
constexpr MethodKernels RIGSOLVE_KERNEL_TABLE = MakeTable();

}  // namespace rigsolve::internal
