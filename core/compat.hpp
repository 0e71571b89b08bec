// The only place where fjdem looks at the Kokkos version. Kokkos 3.4 (Debian 12) and 4.x differ
// in where math functions live, in min/max/abs, in fence labels and in reductions (volatile
// joins). Kernels count with Kokkos::atomic_fetch_add, which both have (atomic_increment is
// deprecated in 4.5, atomic_inc missing in 3.4).
#pragma once
#include <Kokkos_Core.hpp>

#if KOKKOS_VERSION >= 40000
#define FJDEM_KOKKOS_MATH Kokkos
#else
#define FJDEM_KOKKOS_MATH Kokkos::Experimental
#endif

namespace fjdem::compat {

KOKKOS_INLINE_FUNCTION double sqrt(double x) { return FJDEM_KOKKOS_MATH::sqrt(x); }
KOKKOS_INLINE_FUNCTION double cbrt(double x) { return FJDEM_KOKKOS_MATH::cbrt(x); }
KOKKOS_INLINE_FUNCTION double sin(double x) { return FJDEM_KOKKOS_MATH::sin(x); }
KOKKOS_INLINE_FUNCTION double cos(double x) { return FJDEM_KOKKOS_MATH::cos(x); }
KOKKOS_INLINE_FUNCTION double atan2(double y, double x) { return FJDEM_KOKKOS_MATH::atan2(y, x); }
KOKKOS_INLINE_FUNCTION double fabs(double x) { return FJDEM_KOKKOS_MATH::fabs(x); }
KOKKOS_INLINE_FUNCTION bool isfinite(double x) { return FJDEM_KOKKOS_MATH::isfinite(x); }

// Kokkos 3.4 has no Kokkos::min/max/abs.
template <class T>
KOKKOS_INLINE_FUNCTION T min(T a, T b) { return b < a ? b : a; }
template <class T>
KOKKOS_INLINE_FUNCTION T max(T a, T b) { return a < b ? b : a; }
template <class T>
KOKKOS_INLINE_FUNCTION T clamp(T x, T lo, T hi) { return x < lo ? lo : (hi < x ? hi : x); }

inline void fence(const char* label) {
#if KOKKOS_VERSION >= 40000
  Kokkos::fence(label);
#else
  (void)label;
  Kokkos::fence();
#endif
}

}  // namespace fjdem::compat


namespace fjdem::compat {

// N sums reduced together (Kokkos 3.x joins reductions through volatile references, 4.x not).
template <int N>
struct SumArray {
  double v[N];
  KOKKOS_INLINE_FUNCTION SumArray() {
    for (int k = 0; k < N; ++k) v[k] = 0.0;
  }
  KOKKOS_INLINE_FUNCTION SumArray& operator+=(const SumArray& o) {
    for (int k = 0; k < N; ++k) v[k] += o.v[k];
    return *this;
  }
  KOKKOS_INLINE_FUNCTION void operator+=(const volatile SumArray& o) volatile {
    for (int k = 0; k < N; ++k) v[k] += o.v[k];
  }
};

}  // namespace fjdem::compat

namespace Kokkos {
template <int N>
struct reduction_identity<fjdem::compat::SumArray<N>> {
  KOKKOS_FORCEINLINE_FUNCTION static fjdem::compat::SumArray<N> sum() { return fjdem::compat::SumArray<N>(); }
};
}  // namespace Kokkos

#undef FJDEM_KOKKOS_MATH
