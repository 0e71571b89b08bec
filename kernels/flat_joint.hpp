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

#include "core/compat.hpp"
#include "core/contacts.hpp"
#include "core/particles.hpp"
#include "linear_contact.hpp"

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
  KOKKOS_INLINE_FUNCTION int element_count(int dimension) const { return dimension == 2 ? elements : rings * sectors; }
};

enum CrackType : int { kTensionCrack = 1, kShearCrack = 2 };
enum ElementState : int { kUnbonded = 0, kBonded = 1 };

// The trigonometry of the 3D element layout depends only on the sector count, so a kernel
// computes it once per launch instead of three sin/cos per element and step. The values are the
// ones element_geometry computed inline before, so results do not change.
constexpr int kMaxSectors = 64;  // scenes allow 32; the layout test refines to 64
struct SectorTable {
  double cos_mid[kMaxSectors] = {}, sin_mid[kMaxSectors] = {};  // of sector s's mid angle (s + 0.5) alpha
  double half_alpha = 0.0, sin_half_alpha = 0.0;
};

KOKKOS_INLINE_FUNCTION SectorTable sector_table(const FlatJointLaw& law) {
  SectorTable t;
  const double alpha = 2.0 * kPi / law.sectors;
  t.half_alpha = 0.5 * alpha;
  t.sin_half_alpha = compat::sin(0.5 * alpha);
  for (int s = 0; s < law.sectors && s < kMaxSectors; ++s) {
    t.cos_mid[s] = compat::cos((s + 0.5) * alpha);
    t.sin_mid[s] = compat::sin((s + 0.5) * alpha);
  }
  return t;
}

// Area and centroid offset (in the joint frame: 2D along t, 3D along t1, t2) of element e.
template <int Dim>
KOKKOS_INLINE_FUNCTION void element_geometry(const FlatJointLaw& law, const SectorTable& table, int e, double rbar,
                                             double& area, double offset[2]) {
  if constexpr (Dim == 2) {
    const double width = 2.0 * rbar / law.elements;
    area = width;  // unit thickness
    offset[0] = -rbar + (e + 0.5) * width;
    offset[1] = 0.0;
  } else {
    const int ring = e / law.sectors, sector = e % law.sectors;
    const double r_in = rbar * ring / law.rings, r_out = rbar * (ring + 1) / law.rings;
    area = table.half_alpha * (r_out * r_out - r_in * r_in);
    // Centroid of an annular sector.
    const double radius = 2.0 / 3.0 * (r_out * r_out * r_out - r_in * r_in * r_in) / (r_out * r_out - r_in * r_in) *
                          table.sin_half_alpha / table.half_alpha;
    offset[0] = radius * table.cos_mid[sector];
    offset[1] = radius * table.sin_mid[sector];
  }
}

template <int Dim>
KOKKOS_INLINE_FUNCTION void element_geometry(const FlatJointLaw& law, int e, double rbar, double& area, double offset[2]) {
  element_geometry<Dim>(law, sector_table(law), e, rbar, area, offset);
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
};

template <int Dim>
void remap_flat_joints(FlatJointStore<Dim>& j, const Kokkos::View<int*>& previous) {
  j.is_joint = remap_rows(j.is_joint, previous, "fj_is_joint");
  j.frame = remap_rows(j.frame, previous, "fj_frame");
  j.state = remap_rows(j.state, previous, "fj_state");
  j.gap = remap_rows(j.gap, previous, "fj_gap");
  j.normal_force = remap_rows(j.normal_force, previous, "fj_normal_force");
  j.shear_force = remap_rows(j.shear_force, previous, "fj_shear_force");
}

// remap_rows keeps the column count of the old arrays; a first allocation needs it explicitly.
template <int Dim>
FlatJointStore<Dim> allocate_flat_joints(int contacts, int elements) {
  FlatJointStore<Dim> j;
  j.is_joint = Kokkos::View<int*>("fj_is_joint", contacts);
  j.frame = Kokkos::View<double**>("fj_frame", contacts, Dim == 3 ? 3 : 1);
  j.state = Kokkos::View<int**>("fj_state", contacts, elements);
  j.gap = Kokkos::View<double**>("fj_gap", contacts, elements);
  j.normal_force = Kokkos::View<double**>("fj_normal_force", contacts, elements);
  j.shear_force = Kokkos::View<double**>("fj_shear_force", contacts, elements * (Dim - 1));
  return j;
}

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
  explicit CrackBuffer(int cap = 0)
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
    const double len = norm(t1);
    if (len < 1e-12) {
      // Degenerate: any direction normal to n.
      t1 = compat::fabs(n[0]) < 0.9 ? Vec<3>{{1, 0, 0}} : Vec<3>{{0, 1, 0}};
      t1 -= dot(t1, n) * n;
    }
    t1 = (1.0 / norm(t1)) * t1;
    t2 = cross(n, t1);
  }
}

// Everything one joint needs in one step, and what it produces. Used by the kernel and by the
// single-joint tests on the host.
template <int Dim>
struct JointStep {
  Vec<Dim> force_on_b = Vec<Dim>::zero();
  Spin<Dim> moment_on_a = Spin<Dim>::zero(), moment_on_b = Spin<Dim>::zero();
  double elastic_energy = 0.0;
  DissipationSums lost;
  bool touching = false;
  bool separated = false;  // every element unbonded, and open or the surfaces apart (deletion)
};

// Advances one flat joint by one step. Element arrays are accessed through `elem`, which offers
// state(e), gap(e), normal(e), shear(e, k) and on_crack(e, type, position).
template <int Dim, class Elements>
KOKKOS_INLINE_FUNCTION JointStep<Dim> flat_joint_step(const FlatJointLaw& law, const SectorTable& table,
                                                      const Vec<Dim>& xa, const Spin<Dim>& wa, double ra,
                                                      const Vec<Dim>& xb, const Spin<Dim>& wb, double rb,
                                                      const PairGeometry<Dim>& g, double dt, Vec<Dim>& t1,
                                                      const Elements& elem) {
  JointStep<Dim> out;
  const Vec<Dim>& n = g.normal;
  const double rbar = law.radius_multiplier * compat::min(ra, rb);
  const int count = law.element_count(Dim);
  const double kn = law.modulus / (ra + rb);  // per unit area (spec: flat-joint.md, Stiffness)
  const double ks = kn / law.stiffness_ratio;
  if (law.separation_gap > 0.0 && g.gap > law.separation_gap) {
    // The surfaces are further apart than any joint was installed: no interface is left. Element
    // gaps follow the relative rotation, so after large rolling a bonded element can still read
    // "closed"; it is torn off here, in tension.
    for (int e = 0; e < count; ++e) {
      // The energy its springs held the step before is released: by the bond, or lost as slip.
      double area, off[2];
      element_geometry<Dim>(law, table, e, rbar, area, off);
      const double fn = elem.normal(e), fs0 = elem.shear(e, 0), fs1 = Dim == 3 ? elem.shear(e, 1) : 0.0;
      const double held = 0.5 * fn * fn / (kn * area) + 0.5 * (fs0 * fs0 + fs1 * fs1) / (ks * area);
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
  const Spin<Dim> dtheta = dt * (wb - wa);
  if constexpr (Dim == 3) t1 += dt * cross(0.5 * (wa + wb), t1);
  Vec<Dim> t2;
  joint_frame<Dim>(n, t1, t2);
  const Vec<Dim> du = dt * g.relative_velocity;
  const Vec<Dim> du_shear = du - dot(du, n) * n;
  double twist = 0.0;  // twist increment about n (3D, when resisted)
  if constexpr (Dim == 3) {
    if (law.twist) twist = dot(dtheta, n);
  }

  Spin<Dim> element_moment = Spin<Dim>::zero();  // sum of re x f_e, on b
  bool all_open = true, all_unbonded = true;
  for (int e = 0; e < count; ++e) {
    double area, off[2];
    element_geometry<Dim>(law, table, e, rbar, area, off);
    const Vec<Dim> re = off[0] * t1 + off[1] * t2;
    const double dn = dot(du + cross(dtheta, re), n);
    Vec<Dim> ds = du_shear;
    if constexpr (Dim == 3) ds += twist * cross(n, re);
    elem.gap(e) += dn;
    const double gap = elem.gap(e);

    // Shear force in the frame: components along t1 (and t2).
    double fs[2] = {elem.shear(e, 0), Dim == 3 ? elem.shear(e, 1) : 0.0};
    const double fs_start[2] = {fs[0], fs[1]};
    const double step_local[2] = {dot(ds, t1), Dim == 3 ? dot(ds, t2) : 0.0};
    fs[0] -= ks * area * step_local[0];
    fs[1] -= ks * area * step_local[1];

    double fn;
    if (elem.state(e) == kBonded) {
      fn = kn * area * gap;
      const double sigma = fn / area;
      const double tau = compat::sqrt(fs[0] * fs[0] + fs[1] * fs[1]) / area;
      const double before = 0.5 * fn * fn / (kn * area) + 0.5 * (fs[0] * fs[0] + fs[1] * fs[1]) / (ks * area);
      int crack = 0;
      if (sigma > law.tensile_strength) {
        crack = kTensionCrack;  // spec: tension is checked first
        fn = 0.0;
        fs[0] = fs[1] = 0.0;
      } else if (tau > law.cohesion - sigma * law.tan_friction_angle) {
        crack = kShearCrack;
        fn = kn * area * compat::min(gap, 0.0);
        const double limit = law.friction * compat::fabs(fn);
        const double mag = compat::sqrt(fs[0] * fs[0] + fs[1] * fs[1]);
        const double scale = mag > limit ? limit / mag : 1.0;
        fs[0] *= scale;
        fs[1] *= scale;
      }
      if (crack) {
        elem.state(e) = kUnbonded;
        const double after = 0.5 * fn * fn / (kn * area) + 0.5 * (fs[0] * fs[0] + fs[1] * fs[1]) / (ks * area);
        out.lost.v[kBreakageLoss] += before - after;
        out.lost.v[kCracksFormed] += 1.0;
        elem.on_crack(e, crack, g.point + re);
      }
    } else {
      fn = kn * area * compat::min(gap, 0.0);
      const double limit = law.friction * compat::fabs(fn);
      const double mag = compat::sqrt(fs[0] * fs[0] + fs[1] * fs[1]);
      if (mag > limit) {
        const double scale = mag > 0.0 ? limit / mag : 0.0;
        fs[0] *= scale;
        fs[1] *= scale;
      }
      // Slip loss: work done on the element's shear spring minus the change of its energy.
      const double work_in = -0.5 * ((fs_start[0] + fs[0]) * step_local[0] + (fs_start[1] + fs[1]) * step_local[1]);
      const double stored_change = 0.5 * ((fs[0] * fs[0] + fs[1] * fs[1]) - (fs_start[0] * fs_start[0] + fs_start[1] * fs_start[1])) /
                                   (ks * area);
      out.lost.v[kSlipLoss] += work_in - stored_change;
    }
    elem.normal(e) = fn;
    elem.shear(e, 0) = fs[0];
    if constexpr (Dim == 3) elem.shear(e, 1) = fs[1];

    const Vec<Dim> f = -fn * n + fs[0] * t1 + fs[1] * t2;
    out.force_on_b += f;
    element_moment += cross(re, f);
    out.elastic_energy += 0.5 * fn * fn / (kn * area) + 0.5 * (fs[0] * fs[0] + fs[1] * fs[1]) / (ks * area);
    if (elem.state(e) == kBonded || fn < 0.0) out.touching = true;
    if (elem.state(e) == kBonded || gap <= 0.0) all_open = false;
    if (elem.state(e) == kBonded) all_unbonded = false;
  }
  out.moment_on_b = cross(g.point - xb, out.force_on_b) + element_moment;
  out.moment_on_a = cross(g.point - xa, -out.force_on_b) - element_moment;
  out.separated = all_unbonded && g.gap > 0.0 && all_open;
  return out;
}

// The same for one joint on the host (tests): the sector table made on the spot.
template <int Dim, class Elements>
JointStep<Dim> flat_joint_step(const FlatJointLaw& law, const Vec<Dim>& xa, const Spin<Dim>& wa, double ra,
                               const Vec<Dim>& xb, const Spin<Dim>& wb, double rb, const PairGeometry<Dim>& g,
                               double dt, Vec<Dim>& t1, const Elements& elem) {
  return flat_joint_step<Dim>(law, sector_table(law), xa, wa, ra, xb, wb, rb, g, dt, t1, elem);
}

}  // namespace fjdem

namespace fjdem {

// Element arrays of contact c, and the crack buffer, as flat_joint_step wants them.
template <int Dim>
struct ElementAccess {
  FlatJointStore<Dim> j;
  CrackBuffer<Dim> cracks;
  int c, a, b;
  long step;
  double time;
  KOKKOS_INLINE_FUNCTION int& state(int e) const { return j.state(c, e); }
  KOKKOS_INLINE_FUNCTION double& gap(int e) const { return j.gap(c, e); }
  KOKKOS_INLINE_FUNCTION double& normal(int e) const { return j.normal_force(c, e); }
  KOKKOS_INLINE_FUNCTION double& shear(int e, int k) const { return j.shear_force(c, e * (Dim - 1) + k); }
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

// Forces of every listed pair: flat joints where installed, the linear law elsewhere.
template <int Dim>
DissipationSums compute_contacts_with_joints(const Particles<Dim>& p, const ContactStore<Dim>& s,
                                             const FlatJointStore<Dim>& joints, const CrackBuffer<Dim>& cracks,
                                             const FlatJointLaw& fj, const ContactLaw& law, double dt, long step,
                                             double time) {
  auto x = p.x; auto v = p.v; auto omega = p.omega; auto radius = p.radius; auto mass = p.mass;
  auto first = s.first; auto second = s.second; auto shear = s.shear_force;
  auto force = s.force_on_second; auto m_first = s.moment_on_first; auto m_second = s.moment_on_second;
  auto energy = s.elastic_energy; auto magnitude = s.force_magnitude; auto touching = s.touching;
  const SectorTable table = sector_table(fj);  // unused in 2D
  DissipationSums total;
  Kokkos::parallel_reduce("flat_joint_contacts", s.count, KOKKOS_LAMBDA(int c, DissipationSums& lost) {
    const int a = first(c), b = second(c);
    const Vec<Dim> xa = load<Dim>(x, a), xb = load<Dim>(x, b);
    const Spin<Dim> wa = load<kSpinDim<Dim>>(omega, a), wb = load<kSpinDim<Dim>>(omega, b);
    const auto g = pair_geometry<Dim>(xa, load<Dim>(v, a), wa, radius(a), xb, load<Dim>(v, b), wb, radius(b));
    Vec<Dim> f_b;
    Spin<Dim> m_a, m_b;
    if (joints.is_joint(c)) {
      Vec<Dim> t1 = Vec<Dim>::zero();
      if constexpr (Dim == 3) t1 = Vec<3>{{joints.frame(c, 0), joints.frame(c, 1), joints.frame(c, 2)}};
      const ElementAccess<Dim> elem{joints, cracks, c, a, b, step, time};
      const auto out = flat_joint_step<Dim>(fj, table, xa, wa, radius(a), xb, wb, radius(b), g, dt, t1, elem);
      if constexpr (Dim == 3)
        for (int k = 0; k < 3; ++k) joints.frame(c, k) = t1[k];
      f_b = out.force_on_b;
      m_a = out.moment_on_a;
      m_b = out.moment_on_b;
      energy(c) = out.elastic_energy;
      touching(c) = out.touching ? 1 : 0;
      lost += out.lost;
      if (out.separated) joints.is_joint(c) = 0;  // spec: a fully broken, open joint is deleted
      for (int k = 0; k < Dim; ++k) shear(c, k) = 0.0;
    } else {
      Vec<Dim> fs = load<Dim>(shear, c);
      const auto f = linear_pair_force<Dim>(g, xa, radius(a), mass(a), xb, radius(b), mass(b), law, dt, fs);
      store<Dim>(shear, c, fs);
      f_b = f.contact.on_b;
      m_a = f.moment_on_a;
      m_b = f.moment_on_b;
      energy(c) = f.contact.elastic_energy;
      touching(c) = f.contact.touching ? 1 : 0;
      DissipationSums d;
      d.v[kSlipLoss] = f.contact.dissipated;
      lost += d;
    }
    store<Dim>(force, c, f_b);
    store<kSpinDim<Dim>>(m_first, c, m_a);
    store<kSpinDim<Dim>>(m_second, c, m_b);
    magnitude(c) = norm(f_b);
  }, Kokkos::Sum<DissipationSums>(total));
  return total;
}

}  // namespace fjdem
