// The AVX2 build of the packet box query's clip (box_clip_lanes.hpp): this file alone
// is compiled with -mavx2 (CMakeLists.txt), and packet_boxes.cpp calls it only where
// the CPU has AVX2. It defines nothing else: any inline function emitted here could
// be linked into the baseline code (box_clip_lanes.hpp).
#include "render/cpp/box_clip_lanes.hpp"

#if defined(__AVX2__)
#include <immintrin.h>
#endif

namespace celhair::render {

#if defined(__AVX2__)
namespace {

// AVX2's eight lanes for clip_lanes; each compare the ordered predicate of the SSE
// instruction of that name, so the lanes compute what Sse4's do.
struct Avx8 {
  using F = __m256;
  static F load(const float* p) { return _mm256_loadu_ps(p); }
  static void store(float* p, F v) { _mm256_storeu_ps(p, v); }
  static F set1(float x) { return _mm256_set1_ps(x); }
  static F bits(uint32_t x) { return _mm256_castsi256_ps(_mm256_set1_epi32(static_cast<int>(x))); }
  static F valid(const int* slots) {  // lanes whose slot is not 0
    const __m256i v = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(slots));
    return _mm256_castsi256_ps(
        _mm256_andnot_si256(_mm256_cmpeq_epi32(v, _mm256_setzero_si256()), _mm256_set1_epi32(-1)));
  }
  static F add(F a, F b) { return _mm256_add_ps(a, b); }
  static F sub(F a, F b) { return _mm256_sub_ps(a, b); }
  static F mul(F a, F b) { return _mm256_mul_ps(a, b); }
  static F div(F a, F b) { return _mm256_div_ps(a, b); }
  static F min(F a, F b) { return _mm256_min_ps(a, b); }
  static F max(F a, F b) { return _mm256_max_ps(a, b); }
  static F sqrt(F a) { return _mm256_sqrt_ps(a); }
  static F band(F a, F b) { return _mm256_and_ps(a, b); }
  static F bor(F a, F b) { return _mm256_or_ps(a, b); }
  static F bandnot(F a, F b) { return _mm256_andnot_ps(a, b); }  // ~a & b
  static F bxor(F a, F b) { return _mm256_xor_ps(a, b); }
  static F cmpeq(F a, F b) { return _mm256_cmp_ps(a, b, _CMP_EQ_OQ); }
  static F cmplt(F a, F b) { return _mm256_cmp_ps(a, b, _CMP_LT_OS); }
  static F cmpgt(F a, F b) { return _mm256_cmp_ps(a, b, _CMP_GT_OS); }
  static F cmple(F a, F b) { return _mm256_cmp_ps(a, b, _CMP_LE_OS); }
  static F cmpge(F a, F b) { return _mm256_cmp_ps(a, b, _CMP_GE_OS); }
  static int movemask(F a) { return _mm256_movemask_ps(a); }
};

}  // namespace

int clip_eight_avx2(const float* rays, unsigned n, unsigned l, const int* valid, const procedurals::Box& box,
                    const Capsule* cap, const float* tfar, float* t0s, float* t1s) {
  const int crossing = clip_lanes<Avx8>(rays, n, l, valid, box, cap, tfar, t0s, t1s);
  // Back to the baseline code with the upper halves of the vector registers clean:
  // its SSE instructions would otherwise wait on them (a build where GCC had left
  // them dirty, turning a call with a vector argument into a jump, rendered a
  // 240x135 frame 1.07x slower than the four-lane clip).
  _mm256_zeroupper();
  return crossing;
}

bool box_clip_avx2_built() { return true; }

#else

int clip_eight_avx2(const float*, unsigned, unsigned, const int*, const procedurals::Box&, const Capsule*,
                    const float*, float*, float*) {
  return 0;  // never called: box_clip_avx2_built() says so
}

bool box_clip_avx2_built() { return false; }

#endif

}  // namespace celhair::render
