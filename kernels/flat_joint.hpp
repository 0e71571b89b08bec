// The flat-joint contact model (spec: flat-joint.md). A joint is an interface of radius
// Rbar = lambda min(Ra, Rb) at the contact point, normal to the line of centres, split into
// elements: 2D N pieces of a segment (unit thickness), 3D rings x sectors of a disk. Each element
// keeps its notional-surface gap, normal force and shear force; bonded elements break in tension
// or shear (Mohr-Coulomb) and each break is a crack record. Contacts that are not joints (formed
// after installation, or joints deleted after full separation) use the linear law with the same
// normal stiffness (kernels/linear_contact.hpp).
//
// Conventions: normal force Fn,e > 0 in tension; the force of element e on b is
// -Fn,e n + Fs,e (tension pulls b back towards a). Element gaps are measured from the notional
// surfaces made parallel at installation, so a bonded element carries Fn = kn Ae ge and an
// unbonded one kn Ae min(ge, 0); installation sets ge = 0 (bonded, slit) or g0 (gapped).
// Element shear forces are stored in the joint's own frame (2D: t = z x n; 3D: t1 carried with
// the pair's mean rotation, t2 = n x t1), so a rigid rotation leaves them unchanged.
#pragma once
#include <Kokkos_Core.hpp>
#include <type_traits>

#include "core/compat.hpp"
#include "core/contacts.hpp"
#include "core/particles.hpp"
#include "kernels/linear_contact.hpp"

namespace fjdem {

struct FlatJointLaw {
  double modulus = 1e9;              // E*, Pa
  double stiffness_ratio = 1.2;      // kappa = kn / ks
  double friction = 0.3;             // mu of unbonded elements
  double radius_multiplier = 0.5774; // lambda
  double tensile_strength = 6e6;     // sigma_t, Pa
  double cohesion = 12e6;            // c, Pa
  double tan_friction_angle = 0.36397;  // tan(phi_b)
  int elements = 8;                  // 2D: N
  int rings = 2, sectors = 4;        // 3D: Nr x Nalpha
  bool twist = false;                // resist twist (3D), else PFC's bend-only kinematics
  double separation_gap = 0.0;       // m: a joint whose surfaces are further apart is torn off and deleted (0: never)
  // Surfaces `gap` apart are further than any joint was installed: the joint is torn off.
  KOKKOS_INLINE_FUNCTION bool torn_off(double gap) const { return separation_gap > 0.0 && gap > separation_gap; }
  KOKKOS_INLINE_FUNCTION int element_count(int dimension) const { return dimension == 2 ? elements : rings * sectors; }
  // Elements are numbered ring by ring; 2D is one "ring" of its N segments.
  KOKKOS_INLINE_FUNCTION int ring_count(int dimension) const { return dimension == 2 ? 1 : rings; }
  KOKKOS_INLINE_FUNCTION int ring_size(int dimension) const { return dimension == 2 ? elements : sectors; }
};

enum CrackType : int { kTensionCrack = 1, kShearCrack = 2 };
enum ElementState : int { kUnbonded = 0, kBonded = 1 };

// The element layout depends only on the counts, so a kernel computes it once per launch, for an
// interface of unit radius: no division or trigonometry is left per element and step. 3D: ring r's
// area and centroid radius, sector s's mid-angle direction; 2D: the segment width.
constexpr int kMaxRings = 16, kMaxSectors = 64;  // scenes allow 8 and 32; the layout test refines to 16 and 64
struct ElementTable {
  double ring_area[kMaxRings] = {}, ring_inverse_area[kMaxRings] = {}, ring_radius[kMaxRings] = {};
  double cos_mid[kMaxSectors] = {}, sin_mid[kMaxSectors] = {};  // of sector s's mid angle (s + 0.5) alpha
  double segment_width = 0.0, segment_inverse_width = 0.0;      // 2D
};

KOKKOS_INLINE_FUNCTION ElementTable element_table(const FlatJointLaw& law) {
  ElementTable t;
  t.segment_width = 2.0 / law.elements;
  t.segment_inverse_width = 0.5 * law.elements;
  const double alpha = 2.0 * kPi / law.sectors, half_alpha = 0.5 * alpha;
  for (int r = 0; r < law.rings && r < kMaxRings; ++r) {
    const double r_in = static_cast<double>(r) / law.rings, r_out = static_cast<double>(r + 1) / law.rings;
    t.ring_area[r] = half_alpha * (r_out * r_out - r_in * r_in);
    t.ring_inverse_area[r] = 1.0 / t.ring_area[r];
    // Centroid of an annular sector.
    t.ring_radius[r] = 2.0 / 3.0 * (r_out * r_out * r_out - r_in * r_in * r_in) / (r_out * r_out - r_in * r_in) *
                       compat::sin(half_alpha) / half_alpha;
  }
  for (int s = 0; s < law.sectors && s < kMaxSectors; ++s) {
    t.cos_mid[s] = compat::cos((s + 0.5) * alpha);
    t.sin_mid[s] = compat::sin((s + 0.5) * alpha);
  }
  return t;
}

// Element e (3D: in ring `ring`, sector `sector`) of an interface of unit radius: its area, 1 /
// area and centroid offset in the joint frame (2D along t, 3D along t1, t2). For radius rbar the
// area scales with rbar^(Dim-1) and the offset with rbar.
struct UnitElement {
  double area, inverse_area, offset[2];
};
template <int Dim>
KOKKOS_INLINE_FUNCTION UnitElement unit_element(const ElementTable& t, int e, int ring, int sector) {
  if constexpr (Dim == 2) {
    return {t.segment_width, t.segment_inverse_width, {-1.0 + (e + 0.5) * t.segment_width, 0.0}};
  } else {
    const double radius = t.ring_radius[ring];
    return {t.ring_area[ring], t.ring_inverse_area[ring], {radius * t.cos_mid[sector], radius * t.sin_mid[sector]}};
  }
}

// Area and centroid offset of element e of an interface of radius rbar.
template <int Dim>
KOKKOS_INLINE_FUNCTION void element_geometry(const FlatJointLaw& law, const ElementTable& table, int e, double rbar,
                                             double& area, double offset[2]) {
  const int ring = Dim == 2 ? 0 : e / law.sectors, sector = Dim == 2 ? 0 : e % law.sectors;
  const UnitElement u = unit_element<Dim>(table, e, ring, sector);
  area = u.area * (Dim == 2 ? rbar : rbar * rbar);
  offset[0] = u.offset[0] * rbar;
  offset[1] = u.offset[1] * rbar;
}

template <int Dim>
KOKKOS_INLINE_FUNCTION void element_geometry(const FlatJointLaw& law, int e, double rbar, double& area, double offset[2]) {
  element_geometry<Dim>(law, element_table(law), e, rbar, area, offset);
}

// Per-contact flat-joint state, indexed contact x element (remapped with the contact store).
template <int Dim>
struct FlatJointStore {
  Kokkos::View<int*> is_joint;          // 1: a flat joint acts at this contact
  Kokkos::View<double**> frame;         // 3D: t1 (3 components); 2D: unused (1 column)
  Kokkos::View<int**> state;            // ElementState
  Kokkos::View<double**> gap;           // m, notional-surface gap
  Kokkos::View<double**> normal_force;  // N, tension > 0
  Kokkos::View<double**> shear_force;   // N, Dim - 1 components per element, in the frame

  // Every field by its name, once: the remap after a rebuild (all of them are history) and
  // checkpoint save and load walk this list. visit(name, view).
  template <class Self, class Visit>
  static void visit_fields(Self& j, Visit&& visit) {
    visit("is_joint", j.is_joint);
    visit("frame", j.frame);
    visit("state", j.state);
    visit("gap", j.gap);
    visit("normal_force", j.normal_force);
    visit("shear_force", j.shear_force);
  }
};

template <int Dim>
void remap_flat_joints(FlatJointStore<Dim>& j, const Kokkos::View<int*>& previous);

// remap_rows keeps the column count of the old arrays; a first allocation needs it explicitly.
template <int Dim>
FlatJointStore<Dim> allocate_flat_joints(int contacts, int elements);

extern template void remap_flat_joints<2>(FlatJointStore<2>& j, const Kokkos::View<int*>& previous);
extern template void remap_flat_joints<3>(FlatJointStore<3>& j, const Kokkos::View<int*>& previous);
extern template FlatJointStore<2> allocate_flat_joints<2>(int contacts, int elements);
extern template FlatJointStore<3> allocate_flat_joints<3>(int contacts, int elements);

// Micro-cracks in a device buffer; the host drains it (core/cracks).
template <int Dim>
struct CrackBuffer {
  Kokkos::View<int> count;              // records written (may exceed capacity: overflow)
  Kokkos::View<long*> step;
  Kokkos::View<double*> time;
  Kokkos::View<int*> type;              // CrackType
  Kokkos::View<double* [Dim]> position; // element centroid, m
  Kokkos::View<int* [3]> where;         // first particle, second particle, element
  int capacity = 0;
  CrackBuffer() = default;  // none: for simulations without joints, and kernels that record no crack
  explicit CrackBuffer(int cap)
      : count("crack_count"), step("crack_step", cap), time("crack_time", cap), type("crack_type", cap),
        position("crack_position", cap), where("crack_where", cap), capacity(cap) {}
};

// Energy lost in one force evaluation: v[0] slip (friction and dashpots), v[1] elastic energy
// released by broken elements, J; v[2] the number of elements broken (so that the host knows
// without reading the crack buffer whether acoustic emission has work).
using DissipationSums = compat::SumArray<3>;
constexpr int kSlipLoss = 0, kBreakageLoss = 1, kCracksFormed = 2;

// The joint frame: 2D t = z x n; 3D t1 advanced by the mean spin and re-orthogonalised to n.
template <int Dim>
KOKKOS_INLINE_FUNCTION void joint_frame(const Vec<Dim>& n, Vec<Dim>& t1, Vec<Dim>& t2) {
  if constexpr (Dim == 2) {
    t1 = Vec<2>{{-n[1], n[0]}};
    t2 = Vec<2>::zero();
  } else {
    t1 -= dot(t1, n) * n;
    double len = norm(t1);
    if (len < 1e-12) {
      // Degenerate: any direction normal to n.
      t1 = compat::fabs(n[0]) < 0.9 ? Vec<3>{{1, 0, 0}} : Vec<3>{{0, 1, 0}};
      t1 -= dot(t1, n) * n;
      len = norm(t1);
    }
    t1 = (1.0 / len) * t1;
    t2 = cross(n, t1);
  }
}

// Everything one joint needs in one step, and what it produces. Used by the kernel and by the
// single-joint tests on the host.
template <int Dim>
struct JointStep {
  Vec<Dim> force_on_b = Vec<Dim>::zero();
  Spin<Dim> moment_on_a = Spin<Dim>::zero(), moment_on_b = Spin<Dim>::zero();
  DissipationSums lost;
  bool touching = false;
  bool separated = false;  // every element unbonded, and open or the surfaces apart (deletion)
};

// Energy in the springs of an element carrying fn and fs, with 1 / kn, 1 / ks per unit area and
// 1 / its area.
KOKKOS_INLINE_FUNCTION double spring_energy(double fn, const double fs[2], double inverse_kn, double inverse_ks,
                                            double inverse_area) {
  return 0.5 * (fn * fn * inverse_kn + (fs[0] * fs[0] + fs[1] * fs[1]) * inverse_ks) * inverse_area;
}

// The normal force of an unbonded element of normal stiffness kn_area (N/m) at `gap`: compression
// only. Its shear force fs (|fs|^2 = fs_sq) is capped in place at friction x |normal force|.
KOKKOS_INLINE_FUNCTION double frictional_element(double kn_area, double gap, double friction, double fs_sq, double fs[2]) {
  const double fn = kn_area * compat::min(gap, 0.0);
  const double limit = friction * compat::fabs(fn);
  if (fs_sq > limit * limit) {
    const double scale = limit / compat::sqrt(fs_sq);
    fs[0] *= scale;
    fs[1] *= scale;
  }
  return fn;
}

// A bonded element whose force passed its strength this step: it breaks (tension: its forces
// drop to zero; shear: it becomes frictional), the energy its springs give up is booked as
// breakage, and a crack is recorded at its centroid (the joint's point plus `offset`). Returns
// its normal force.
template <int Dim, class Elements>
KOKKOS_INLINE_FUNCTION double break_element(const FlatJointLaw& law, const Elements& elem, int e, int crack,
                                            double kn_area, double gap, double fs_sq, double fs[2], double inverse_kn,
                                            double inverse_ks, double inverse_area, const Vec<Dim>& point,
                                            const Vec<Dim>& offset, DissipationSums& lost) {
  double fn = kn_area * gap;
  const double before = spring_energy(fn, fs, inverse_kn, inverse_ks, inverse_area);
  if (crack == kTensionCrack) {
    fn = 0.0;
    fs[0] = fs[1] = 0.0;
  } else {
    fn = frictional_element(kn_area, gap, law.friction, fs_sq, fs);
  }
  elem.state(e) = kUnbonded;
  lost.v[kBreakageLoss] += before - spring_energy(fn, fs, inverse_kn, inverse_ks, inverse_area);
  lost.v[kCracksFormed] += 1.0;
  elem.on_crack(e, crack, point + offset);
  return fn;
}

// What the step and the energy both derive from a joint's two radii: the interface radius Rbar,
// the scale of element areas (unit area x Rbar^(Dim-1)), and the stiffness per unit area
// (spec: flat-joint.md, Stiffness) with its inverses.
struct JointScales {
  double rbar, area_scale, inverse_area_scale, kn, ks, inverse_kn, inverse_ks;
};
template <int Dim>
KOKKOS_INLINE_FUNCTION JointScales joint_scales(const FlatJointLaw& law, double ra, double rb) {
  JointScales j;
  j.rbar = law.radius_multiplier * compat::min(ra, rb);
  j.area_scale = Dim == 2 ? j.rbar : j.rbar * j.rbar;
  j.inverse_area_scale = 1.0 / j.area_scale;
  j.kn = law.modulus / (ra + rb);
  j.ks = j.kn / law.stiffness_ratio;
  j.inverse_kn = (ra + rb) / law.modulus;
  j.inverse_ks = j.inverse_kn * law.stiffness_ratio;
  return j;
}

// The step's relative motion of a joint's two surfaces in its frame (t1, t2, n), and the
// joint's scales: everything its elements need. Computing it is a chain of square roots and
// divisions that the elements wait for, so the host kernel forms it for a batch of joints first
// and then runs their element loops: the chains of different joints overlap.
template <int Dim>
struct JointMotion {
  JointScales scales;
  Vec<Dim> t2;
  double du_n, du_t[2], bend[2], twist;  // shear step along t1, t2; opening per unit offset along t1, t2; twist about n
};

// t1 is advanced by the mean spin here.
template <int Dim>
KOKKOS_FORCEINLINE_FUNCTION JointMotion<Dim> joint_motion(const FlatJointLaw& law, const JointScales& scales,
                                                          const Spin<Dim>& wa, const Spin<Dim>& wb,
                                                          const PairGeometry<Dim>& g, double dt, Vec<Dim>& t1) {
  JointMotion<Dim> m;
  m.scales = scales;
  const Vec<Dim>& n = g.normal;
  const Spin<Dim> dtheta = dt * (wb - wa);
  if constexpr (Dim == 3) t1 += dt * cross(0.5 * (wa + wb), t1);
  joint_frame<Dim>(n, t1, m.t2);
  const Vec<Dim> du = dt * g.relative_velocity;
  m.du_n = dot(du, n);
  m.du_t[0] = dot(du, t1);
  m.du_t[1] = 0.0;
  m.twist = 0.0;
  if constexpr (Dim == 3) {
    m.du_t[1] = dot(du, m.t2);
    const Vec<3> n_x_dtheta = cross(n, dtheta);
    m.bend[0] = dot(t1, n_x_dtheta);
    m.bend[1] = dot(m.t2, n_x_dtheta);
    if (law.twist) m.twist = dot(dtheta, n);
  } else {
    m.bend[0] = -dtheta[0];
    m.bend[1] = 0.0;
  }
  return m;
}

// A joint whose surfaces are further apart than any joint was installed: no interface is left.
template <int Dim, class Elements>
KOKKOS_INLINE_FUNCTION JointStep<Dim> tear_off_joint(const FlatJointLaw& law, const ElementTable& table,
                                                     const JointScales& scales, const PairGeometry<Dim>& g,
                                                     const Elements& elem) {
  JointStep<Dim> out;
  const double rbar = scales.rbar, inverse_kn = scales.inverse_kn, inverse_ks = scales.inverse_ks;
  const int count = law.element_count(Dim);
  // Element gaps follow the relative rotation, so after large rolling a bonded element can still
  // read "closed"; it is torn off here, in tension.
  for (int e = 0; e < count; ++e) {
    // The energy its springs held the step before is released: by the bond, or lost as slip.
    double area, offset[2];
    element_geometry<Dim>(law, table, e, rbar, area, offset);
    const double fs[2] = {elem.shear(e, 0), Dim == 3 ? elem.shear(e, 1) : 0.0};
    const double held = spring_energy(elem.normal(e), fs, inverse_kn, inverse_ks, 1.0 / area);
    if (elem.state(e) == kBonded) {
      elem.state(e) = kUnbonded;
      elem.on_crack(e, kTensionCrack, g.point);
      out.lost.v[kCracksFormed] += 1.0;
      out.lost.v[kBreakageLoss] += held;
    } else {
      out.lost.v[kSlipLoss] += held;
    }
    elem.normal(e) = 0.0;
    for (int k = 0; k < Dim - 1; ++k) elem.shear(e, k) = 0.0;
  }
  out.separated = true;
  return out;
}

// Advances one flat joint's elements by one step, with its motion m, and sums their forces.
// Element arrays are accessed through `elem`, which offers state(e), gap(e), normal(e),
// shear(e, k) and on_crack(e, type, position).
//
// The element loop works in the joint frame (t1, t2, n), right-handed with t2 = n x t1: an
// element at offset re = o0 t1 + o1 t2 opens by du.n + o0 (t1 . (n x dtheta)) + o1 (t2 . (n x
// dtheta)), and its force -fn n + fs0 t1 + fs1 t2 adds re x f = -o1 fn t1 + o0 fn t2 + (o0 fs1 -
// o1 fs0) n to the moment. So each element costs a few multiply-adds; the vectors are formed once
// per joint. 2D is the same with t1 = t = z x n and o1 = 0 (n x dtheta along -t: -dtheta).
template <int Dim, class Elements>
KOKKOS_FORCEINLINE_FUNCTION JointStep<Dim> joint_elements(const FlatJointLaw& law, const ElementTable& table,
                                                          const JointMotion<Dim>& m, const Vec<Dim>& xa,
                                                          const Vec<Dim>& xb, const PairGeometry<Dim>& g,
                                                          const Vec<Dim>& t1, const Elements& elem) {
  JointStep<Dim> out;
  const Vec<Dim>& n = g.normal;
  const Vec<Dim>& t2 = m.t2;
  const double rbar = m.scales.rbar, area_scale = m.scales.area_scale, inverse_area_scale = m.scales.inverse_area_scale;
  const double kn = m.scales.kn, ks = m.scales.ks, inverse_kn = m.scales.inverse_kn, inverse_ks = m.scales.inverse_ks;
  const double du_n = m.du_n, du_t[2] = {m.du_t[0], m.du_t[1]}, bend[2] = {m.bend[0], m.bend[1]}, twist = m.twist;

  // Sums over the elements, in the joint frame: force (along n, t1, t2) and moment (t1, t2, n).
  // 2D has no t2 component (fs[1] would stay +0): it is left out, which changes no bit.
  double force_n = 0.0, force_t[2] = {0.0, 0.0}, moment_frame[3] = {0.0, 0.0, 0.0};
  bool all_open = true, all_unbonded = true;
  const int rings = law.ring_count(Dim), sectors = law.ring_size(Dim);
  for (int ring = 0, e = 0; ring < rings; ++ring) {
    for (int sector = 0; sector < sectors; ++sector, ++e) {
      const UnitElement u = unit_element<Dim>(table, e, ring, sector);
      const double area = u.area * area_scale, inverse_area = u.inverse_area * inverse_area_scale;
      const double o0 = u.offset[0] * rbar, o1 = Dim == 3 ? u.offset[1] * rbar : 0.0;
      const double gap = elem.gap(e) + du_n + o0 * bend[0] + o1 * bend[1];
      elem.gap(e) = gap;

      // Shear force in the frame: components along t1 (and t2). Without twist the step is du_t.
      double step_local[2] = {du_t[0], du_t[1]};
      if (law.twist) {
        step_local[0] -= twist * o1;
        step_local[1] += twist * o0;
      }
      const double ks_area = ks * area, kn_area = kn * area;
      const double fs_start[2] = {elem.shear(e, 0), Dim == 3 ? elem.shear(e, 1) : 0.0};
      double fs[2] = {fs_start[0] - ks_area * step_local[0], Dim == 3 ? fs_start[1] - ks_area * step_local[1] : 0.0};
      const double fs_sq = Dim == 3 ? fs[0] * fs[0] + fs[1] * fs[1] : fs[0] * fs[0];

      bool bonded = elem.state(e) == kBonded;
      double fn;
      if (bonded) {
        fn = kn_area * gap;
        // Strength as forces on the element: tension first (spec), then Mohr-Coulomb |fs| > (c - sigma tan phi_b) A.
        const double shear_limit = (law.cohesion - fn * inverse_area * law.tan_friction_angle) * area;
        const int crack = fn > law.tensile_strength * area                             ? kTensionCrack
                          : (shear_limit < 0.0 || fs_sq > shear_limit * shear_limit) ? kShearCrack
                                                                                      : 0;
        if (crack) {
          // Rare (each element breaks once): out of the way of the loop.
          fn = break_element<Dim>(law, elem, e, crack, kn_area, gap, fs_sq, fs, inverse_kn, inverse_ks, inverse_area,
                                  g.point, o0 * t1 + o1 * t2, out.lost);
          bonded = false;
        }
      } else {
        fn = frictional_element(kn_area, gap, law.friction, fs_sq, fs);
        // Slip loss: work done on the element's shear spring minus the change of its energy.
        const double work_in = -0.5 * ((fs_start[0] + fs[0]) * step_local[0] + (fs_start[1] + fs[1]) * step_local[1]);
        const double stored_change = 0.5 * ((fs[0] * fs[0] + fs[1] * fs[1]) - (fs_start[0] * fs_start[0] + fs_start[1] * fs_start[1])) *
                                     inverse_ks * inverse_area;
        out.lost.v[kSlipLoss] += work_in - stored_change;
      }
      elem.normal(e) = fn;
      elem.shear(e, 0) = fs[0];
      if constexpr (Dim == 3) elem.shear(e, 1) = fs[1];

      force_n -= fn;
      force_t[0] += fs[0];
      if constexpr (Dim == 3) {
        force_t[1] += fs[1];
        moment_frame[0] -= o1 * fn;
        moment_frame[2] += o0 * fs[1] - o1 * fs[0];
      }
      moment_frame[1] += o0 * fn;
      if (bonded || fn < 0.0) out.touching = true;
      if (bonded || gap <= 0.0) all_open = false;
      if (bonded) all_unbonded = false;
    }
  }
  Spin<Dim> element_moment;  // sum of re x f_e, on b
  if constexpr (Dim == 3) {
    out.force_on_b = force_n * n + force_t[0] * t1 + force_t[1] * t2;
    element_moment = moment_frame[0] * t1 + moment_frame[1] * t2 + moment_frame[2] * n;
  } else {
    out.force_on_b = force_n * n + force_t[0] * t1;
    element_moment = Spin<2>{{moment_frame[1]}};  // re x f = o0 fn about z
  }
  out.moment_on_b = cross(g.point - xb, out.force_on_b) + element_moment;
  out.moment_on_a = cross(g.point - xa, -out.force_on_b) - element_moment;
  out.separated = all_unbonded && g.gap > 0.0 && all_open;
  return out;
}

// Advances one flat joint by one step (spec: flat-joint.md). Element arrays are accessed through
// `elem`, which offers state(e), gap(e), normal(e), shear(e, k) and on_crack(e, type, position).
template <int Dim, class Elements>
KOKKOS_FORCEINLINE_FUNCTION JointStep<Dim> flat_joint_step(const FlatJointLaw& law, const ElementTable& table,
                                                           const Vec<Dim>& xa, const Spin<Dim>& wa, double ra,
                                                           const Vec<Dim>& xb, const Spin<Dim>& wb, double rb,
                                                           const PairGeometry<Dim>& g, double dt, Vec<Dim>& t1,
                                                           const Elements& elem) {
  const JointScales scales = joint_scales<Dim>(law, ra, rb);
  if (law.torn_off(g.gap)) return tear_off_joint<Dim>(law, table, scales, g, elem);
  const JointMotion<Dim> m = joint_motion<Dim>(law, scales, wa, wb, g, dt, t1);
  return joint_elements<Dim>(law, table, m, xa, xb, g, t1, elem);
}

// Elastic energy held by a joint's elements (J), from the forces its last step left: the step
// itself does not sum it, since only samples and energy checks ask for it (spec: flat-joint.md,
// Energy).
template <int Dim, class Elements>
KOKKOS_INLINE_FUNCTION double joint_elastic_energy(const FlatJointLaw& law, const ElementTable& table, double ra,
                                                   double rb, const Elements& elem) {
  const JointScales scales = joint_scales<Dim>(law, ra, rb);
  const int rings = law.ring_count(Dim), sectors = law.ring_size(Dim);
  double energy = 0.0;
  for (int ring = 0, e = 0; ring < rings; ++ring) {
    for (int sector = 0; sector < sectors; ++sector, ++e) {
      const double inverse_area = unit_element<Dim>(table, e, ring, sector).inverse_area * scales.inverse_area_scale;
      const double fs[2] = {elem.shear(e, 0), Dim == 3 ? elem.shear(e, 1) : 0.0};
      energy += spring_energy(elem.normal(e), fs, scales.inverse_kn, scales.inverse_ks, inverse_area);
    }
  }
  return energy;
}

// The same for one joint (the tests): the element table made on the spot.
template <int Dim, class Elements>
KOKKOS_INLINE_FUNCTION JointStep<Dim> flat_joint_step(const FlatJointLaw& law, const Vec<Dim>& xa, const Spin<Dim>& wa,
                                                      double ra, const Vec<Dim>& xb, const Spin<Dim>& wb, double rb,
                                                      const PairGeometry<Dim>& g, double dt, Vec<Dim>& t1,
                                                      const Elements& elem) {
  return flat_joint_step<Dim>(law, element_table(law), xa, wa, ra, xb, wb, rb, g, dt, t1, elem);
}

}  // namespace fjdem

namespace fjdem {

// Element arrays of contact c, and the crack buffer, as flat_joint_step wants them: pointers to
// the contact's first element, so that the element loop reads no View metadata. Element e is
// `stride` entries further on (1 with the host's LayoutRight, known when compiling; the contact
// count with a GPU's LayoutLeft, where neighbouring threads then read neighbouring words).
template <int Dim>
struct ElementAccess {
  using Layout = typename Kokkos::View<double**>::array_layout;
  static constexpr bool kContiguous = std::is_same_v<Layout, Kokkos::LayoutRight>;
  int* state_;
  double *gap_, *normal_, *shear_;
  size_t stride_;
  const CrackBuffer<Dim>& cracks;  // a reference to the kernel's copy: nothing is copied per contact
  int a, b;
  long step;
  double time;
  KOKKOS_INLINE_FUNCTION ElementAccess(const FlatJointStore<Dim>& j, const CrackBuffer<Dim>& cracks, int c, int a,
                                       int b, long step, double time)
      : state_(&j.state(c, 0)), gap_(&j.gap(c, 0)), normal_(&j.normal_force(c, 0)), shear_(&j.shear_force(c, 0)),
        stride_(j.gap.stride(1)), cracks(cracks), a(a), b(b), step(step), time(time) {}
  KOKKOS_FORCEINLINE_FUNCTION size_t at(int e) const {
    if constexpr (kContiguous) return static_cast<size_t>(e);
    else return static_cast<size_t>(e) * stride_;
  }
  KOKKOS_FORCEINLINE_FUNCTION int& state(int e) const { return state_[at(e)]; }
  KOKKOS_FORCEINLINE_FUNCTION double& gap(int e) const { return gap_[at(e)]; }
  KOKKOS_FORCEINLINE_FUNCTION double& normal(int e) const { return normal_[at(e)]; }
  KOKKOS_FORCEINLINE_FUNCTION double& shear(int e, int k) const { return shear_[at(e * (Dim - 1) + k)]; }
  KOKKOS_INLINE_FUNCTION void on_crack(int e, int type, const Vec<Dim>& position) const {
    const int slot = Kokkos::atomic_fetch_add(&cracks.count(), 1);
    if (slot >= cracks.capacity) return;  // the host sees count > capacity and stops the run
    cracks.step(slot) = step;
    cracks.time(slot) = time;
    cracks.type(slot) = type;
    for (int k = 0; k < Dim; ++k) cracks.position(slot, k) = position[k];
    cracks.where(slot, 0) = a;
    cracks.where(slot, 1) = b;
    cracks.where(slot, 2) = e;
  }
};

// The elastic energy of every joint into contacts.elastic_energy (the force kernel leaves it to
// this; other contacts' it writes itself).
template <int Dim>
void store_joint_energies(const Particles<Dim>& p, const ContactStore<Dim>& s, const FlatJointStore<Dim>& joints,
                          const FlatJointLaw& fj);
extern template void store_joint_energies<2>(const Particles<2>&, const ContactStore<2>&, const FlatJointStore<2>&,
                                             const FlatJointLaw&);
extern template void store_joint_energies<3>(const Particles<3>&, const ContactStore<3>&, const FlatJointStore<3>&,
                                             const FlatJointLaw&);

// Forces of every listed pair: flat joints where installed, the linear law elsewhere. The
// dissipation and crack count of this evaluation go to `lost` on the device: no read-back.
// skip, when given: particles whose pairs (as first particle) are left out of `lost` (a rank's
// ghosts, core/halo_hook.hpp: each pair is then counted once over the ranks).
template <int Dim>
void compute_contacts_with_joints(const Particles<Dim>& p, const ContactStore<Dim>& s, const FlatJointStore<Dim>& joints,
                                  const CrackBuffer<Dim>& cracks, const FlatJointLaw& fj, const ContactLaw& law,
                                  double dt, long step, double time, const Kokkos::View<DissipationSums>& lost,
                                  const Kokkos::View<unsigned char*>& skip = Kokkos::View<unsigned char*>());
extern template void compute_contacts_with_joints<2>(const Particles<2>&, const ContactStore<2>&,
                                                     const FlatJointStore<2>&, const CrackBuffer<2>&,
                                                     const FlatJointLaw&, const ContactLaw&, double, long, double,
                                                     const Kokkos::View<DissipationSums>&,
                                                     const Kokkos::View<unsigned char*>&);
extern template void compute_contacts_with_joints<3>(const Particles<3>&, const ContactStore<3>&,
                                                     const FlatJointStore<3>&, const CrackBuffer<3>&,
                                                     const FlatJointLaw&, const ContactLaw&, double, long, double,
                                                     const Kokkos::View<DissipationSums>&,
                                                     const Kokkos::View<unsigned char*>&);

}  // namespace fjdem
