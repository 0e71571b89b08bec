// Small fixed-size vectors for per-particle and per-contact physics. A rotation (angular
// velocity, moment) has 1 component in 2D (about z) and 3 in 3D: Spin<Dim>.
#pragma once
#include "core/compat.hpp"

namespace fjdem {

template <int N>
struct Vec {
  double c[N];
  KOKKOS_INLINE_FUNCTION double& operator[](int k) { return c[k]; }
  KOKKOS_INLINE_FUNCTION double operator[](int k) const { return c[k]; }
  KOKKOS_INLINE_FUNCTION static Vec zero() {
    Vec r{};
    for (int k = 0; k < N; ++k) r.c[k] = 0.0;
    return r;
  }
};

template <int Dim>
constexpr int kSpinDim = Dim == 2 ? 1 : 3;
template <int Dim>
using Spin = Vec<kSpinDim<Dim>>;

template <int N>
KOKKOS_INLINE_FUNCTION Vec<N> operator+(Vec<N> a, const Vec<N>& b) {
  for (int k = 0; k < N; ++k) a.c[k] += b.c[k];
  return a;
}
template <int N>
KOKKOS_INLINE_FUNCTION Vec<N> operator-(Vec<N> a, const Vec<N>& b) {
  for (int k = 0; k < N; ++k) a.c[k] -= b.c[k];
  return a;
}
template <int N>
KOKKOS_INLINE_FUNCTION Vec<N> operator-(Vec<N> a) {
  for (int k = 0; k < N; ++k) a.c[k] = -a.c[k];
  return a;
}
template <int N>
KOKKOS_INLINE_FUNCTION Vec<N> operator*(double s, Vec<N> a) {
  for (int k = 0; k < N; ++k) a.c[k] *= s;
  return a;
}
template <int N>
KOKKOS_INLINE_FUNCTION Vec<N>& operator+=(Vec<N>& a, const Vec<N>& b) {
  for (int k = 0; k < N; ++k) a.c[k] += b.c[k];
  return a;
}
template <int N>
KOKKOS_INLINE_FUNCTION Vec<N>& operator-=(Vec<N>& a, const Vec<N>& b) {
  for (int k = 0; k < N; ++k) a.c[k] -= b.c[k];
  return a;
}
template <int N>
KOKKOS_INLINE_FUNCTION double dot(const Vec<N>& a, const Vec<N>& b) {
  double s = 0.0;
  for (int k = 0; k < N; ++k) s += a.c[k] * b.c[k];
  return s;
}
template <int N>
KOKKOS_INLINE_FUNCTION double norm(const Vec<N>& a) { return compat::sqrt(dot(a, a)); }

// omega x r: 2D (spin about z) and 3D.
KOKKOS_INLINE_FUNCTION Vec<2> cross(const Vec<1>& w, const Vec<2>& r) { return {{-w.c[0] * r.c[1], w.c[0] * r.c[0]}}; }
// r x F: the z-moment in 2D.
KOKKOS_INLINE_FUNCTION Vec<1> cross(const Vec<2>& r, const Vec<2>& f) { return {{r.c[0] * f.c[1] - r.c[1] * f.c[0]}}; }
KOKKOS_INLINE_FUNCTION Vec<3> cross(const Vec<3>& a, const Vec<3>& b) {
  return {{a.c[1] * b.c[2] - a.c[2] * b.c[1], a.c[2] * b.c[0] - a.c[0] * b.c[2], a.c[0] * b.c[1] - a.c[1] * b.c[0]}};
}

// Row i of an (n x N) View as a Vec.
template <int N, class View>
KOKKOS_INLINE_FUNCTION Vec<N> load(const View& v, int i) {
  Vec<N> r;
  for (int k = 0; k < N; ++k) r.c[k] = v(i, k);
  return r;
}
template <int N, class View>
KOKKOS_INLINE_FUNCTION void store(const View& v, int i, const Vec<N>& a) {
  for (int k = 0; k < N; ++k) v(i, k) = a.c[k];
}

}  // namespace fjdem
