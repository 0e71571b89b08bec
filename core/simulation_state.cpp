// The whole state of the time loop into / out of a checkpoint (core/simulation.hpp; layout in
// docs/checkpoint.md).
#include "core/simulation.hpp"

#include <algorithm>
#include <string>
#include <type_traits>
#include <utility>

#include "core/errors.hpp"
#include "core/state_archive.hpp"
#include "core/transfer.hpp"

namespace fjdem {

namespace {

// The terms of the energy balance, named once for save and load.
template <class Energy, class Visit>
void visit_energy(Energy& e, Visit&& visit) {
  visit("slip_and_viscous", e.slip_and_viscous);
  visit("damping", e.damping);
  visit("bond_breakage", e.bond_breakage);
  visit("wall_work", e.wall_work);
  visit("gravity_work", e.gravity_work);
  visit("initial", e.initial);
}

template <int Dim>
void save_loads(StateWriter& w, const std::vector<WallLoad<Dim>>& loads) {
  std::vector<double> force, normal_force, stiffness, elastic, power;
  for (const auto& l : loads) {
    for (int k = 0; k < Dim; ++k) force.push_back(l.force[k]);
    normal_force.push_back(l.normal_force);
    stiffness.push_back(l.stiffness);
    elastic.push_back(l.elastic);
    power.push_back(l.power);
  }
  w.vector("force", force);
  w.vector("normal_force", normal_force);
  w.vector("stiffness", stiffness);
  w.vector("elastic", elastic);
  w.vector("power", power);
}

template <int Dim>
void load_loads(StateReader& r, std::vector<WallLoad<Dim>>& loads) {
  const auto force = r.vector<double>("force"), normal_force = r.vector<double>("normal_force");
  const auto stiffness = r.vector<double>("stiffness"), elastic = r.vector<double>("elastic");
  const auto power = r.vector<double>("power");
  const std::size_t n = normal_force.size();
  if (force.size() != n * Dim || stiffness.size() != n || elastic.size() != n || power.size() != n)
    r.fail("the wall loads have inconsistent lengths");
  loads.assign(n, WallLoad<Dim>{});
  for (std::size_t w = 0; w < n; ++w) {
    for (int k = 0; k < Dim; ++k) loads[w].force[k] = force[w * Dim + k];
    loads[w].normal_force = normal_force[w];
    loads[w].stiffness = stiffness[w];
    loads[w].elastic = elastic[w];
    loads[w].power = power[w];
  }
}

}  // namespace

template <int Dim>
void Simulation<Dim>::save_state(StateWriter& w) const {
  // Cracks a regather took off the device live on the host until the next drain; a checkpoint
  // holds only the device's, so the driver drains first (as it does at every sample).
  if (!pending_cracks_.empty())
    throw RuntimeError(std::to_string(pending_cracks_.size()) + " cracks not drained before a checkpoint");
  sync_energy();
  sync_loads();
  refresh_joint_energies();  // the checkpoint holds every contact's energy
  w.value("dimension", Dim);
  w.value("step", step_);
  w.value("time", time_);
  w.value("dt", dt_);
  w.value("critical_dt", critical_dt_);
  w.value("cracks_since_ae", cracks_since_ae_);
  {
    auto g = w.group("energy");
    visit_energy(energy_, [&w](const char* name, double v) { w.value(name, v); });
  }
  {
    const auto& p = particles_;
    auto g = w.group("particles");
    w.value("count", p.count);
    Particles<Dim>::visit_fields(p, [&w](const char* name, const auto& view) { w.view(name, view); });
  }
  {
    // The list itself, not only its history: a list rebuilt at the restart would order (and so
    // sum) the contacts differently from the uninterrupted run.
    const auto& c = contacts_;
    auto g = w.group("contacts");
    w.value("count", c.count);
    w.value("capacity", c.capacity);
    ContactStore<Dim>::visit_fields(c, [&w](const char* name, const auto& view, auto) { w.view(name, view); });
  }
  {
    auto g = w.group("neighbors");
    w.value("skin", neighbors_.skin());
    w.value("range", neighbors_.range());
    w.value("rebuilds", neighbors_.rebuilds());
    w.view("x_at_build", neighbors_.positions_at_build());
    w.view("r_at_build", neighbors_.radii_at_build());
  }
  {
    auto g = w.group("walls");
    std::vector<int> kind;
    std::vector<double> point, normal, velocity, radius, radial_velocity, friction;
    for (int i = 0; i < walls_.count; ++i) {
      const auto& wall = walls_.wall[i];
      kind.push_back(wall.kind);
      for (int k = 0; k < Dim; ++k) {
        point.push_back(wall.point[k]);
        normal.push_back(wall.normal[k]);
        velocity.push_back(wall.velocity[k]);
      }
      radius.push_back(wall.radius);
      radial_velocity.push_back(wall.radial_velocity);
      friction.push_back(wall.friction);
    }
    w.value("count", walls_.count);
    w.vector("kind", kind);
    w.vector("point", point);
    w.vector("normal", normal);
    w.vector("velocity", velocity);
    w.vector("radius", radius);
    w.vector("radial_velocity", radial_velocity);
    w.vector("friction", friction);
    w.view("shear", wall_shear_);
    {
      auto l = w.group("loads");
      save_loads<Dim>(w, wall_loads_);
    }
  }
  if (config_.flat_joints) {
    auto g = w.group("flat_joints");
    FlatJointStore<Dim>::visit_fields(joints_, [&w](const char* name, const auto& view) { w.view(name, view); });
    // Cracks not yet drained (the driver drains at its samples; a checkpoint may fall between).
    auto c = w.group("cracks");
    int count = 0;
    copy_to_host(count, cracks_.count);
    const int held = std::min(count, cracks_.capacity);
    const auto used = std::make_pair(0, held);
    w.value("count", count);
    w.value("capacity", cracks_.capacity);
    w.view("step", Kokkos::subview(cracks_.step, used));
    w.view("time", Kokkos::subview(cracks_.time, used));
    w.view("type", Kokkos::subview(cracks_.type, used));
    w.view("position", Kokkos::subview(cracks_.position, used, Kokkos::ALL()));
    w.view("where", Kokkos::subview(cracks_.where, used, Kokkos::ALL()));
  }
  if (ae_) {
    auto g = w.group("acoustic_emission");
    ae_->save_checkpoint(w);
  }
  if (membrane_) {
    {
      auto l = w.group("membrane_load");
      save_loads<Dim>(w, {membrane_load_});
    }
    auto g = w.group("membrane");
    membrane_->save_checkpoint(w);
  }
}

template <int Dim>
void Simulation<Dim>::load_state(StateReader& r) {
  if (r.integer("dimension") != Dim) r.fail("written by a " + std::to_string(r.integer("dimension")) + "D run");
  step_ = r.integer("step");
  clean_step_ = step_;  // a checkpoint is written from a checked state
  time_ = r.real("time");
  dt_ = r.real("dt");
  critical_dt_ = r.real("critical_dt");
  cracks_since_ae_ = r.flag("cracks_since_ae");
  {
    auto g = r.group("energy");
    visit_energy(energy_, [&r](const char* name, double& v) { r.value_into(name, v); });
    using T = StepTallies;
    auto host = Kokkos::create_mirror_view(tallies_.energy);
    host(T::kDamping) = energy_.damping;
    host(T::kSlipAndViscous) = energy_.slip_and_viscous;
    host(T::kBondBreakage) = energy_.bond_breakage;
    host(T::kWallWork) = energy_.wall_work;
    copy_to_device(tallies_.energy, host);
    energy_on_host_ = true;
  }
  {
    // Into the existing Views: the driver shares them (particles() hands them out).
    const auto& p = particles_;
    auto g = r.group("particles");
    if (r.integer("count") != p.count)
      r.fail("holds " + std::to_string(r.integer("count")) + " particles, this run has " + std::to_string(p.count));
    Particles<Dim>::visit_fields(p, [&r](const char* name, const auto& view) { r.view_into(name, view); });
  }
  {
    auto& c = contacts_;
    auto g = r.group("contacts");
    c.count = static_cast<int>(r.integer("count"));
    c.capacity = static_cast<int>(r.integer("capacity"));
    ContactStore<Dim>::visit_fields(c, [&r](const char* name, auto& view, auto) {
      view = r.view<std::decay_t<decltype(view)>>(name, name);
    });
    if (c.row_start.extent(0) != static_cast<size_t>(particles_.count + 1) ||
        c.first.extent(0) != static_cast<size_t>(c.count) || c.shear_force.extent(0) != static_cast<size_t>(c.count) ||
        c.force_on_second.extent(0) != static_cast<size_t>(c.capacity))
      r.fail("the contact list does not fit its counts");
  }
  {
    auto g = r.group("neighbors");
    if (r.real("skin") != neighbors_.skin() || r.real("range") != neighbors_.range())
      r.fail("the neighbour search skin or range differs from this run's (another scene or specimen?)");
    neighbors_.restore(r.view<typename Particles<Dim>::Vectors>("x_at_build", "x_at_build"),
                       r.view<Kokkos::View<double*>>("r_at_build", "r_at_build"),
                       static_cast<int>(r.integer("rebuilds")));
  }
  {
    auto g = r.group("walls");
    if (r.integer("count") != walls_.count)
      r.fail("holds " + std::to_string(r.integer("count")) + " walls, this run has " + std::to_string(walls_.count));
    const auto kind = r.vector<int>("kind");
    const auto point = r.vector<double>("point"), normal = r.vector<double>("normal");
    const auto velocity = r.vector<double>("velocity"), radius = r.vector<double>("radius");
    const auto radial_velocity = r.vector<double>("radial_velocity"), friction = r.vector<double>("friction");
    const std::size_t n = walls_.count;
    if (kind.size() != n || point.size() != n * Dim || normal.size() != n * Dim || velocity.size() != n * Dim ||
        radius.size() != n || radial_velocity.size() != n || friction.size() != n)
      r.fail("the walls have inconsistent lengths");
    for (std::size_t i = 0; i < n; ++i) {
      auto& wall = walls_.wall[i];
      wall.kind = kind[i];
      for (int k = 0; k < Dim; ++k) {
        wall.point[k] = point[i * Dim + k];
        wall.normal[k] = normal[i * Dim + k];
        wall.velocity[k] = velocity[i * Dim + k];
      }
      wall.radius = radius[i];
      wall.radial_velocity = radial_velocity[i];
      wall.friction = friction[i];
    }
    r.view_into("shear", wall_shear_);
    Kokkos::deep_copy(wall_partials_.active, 1);  // the restored histories are read on the next step
    auto l = r.group("loads");
    load_loads<Dim>(r, wall_loads_);
  }
  if (config_.flat_joints) {
    auto g = r.group("flat_joints");
    FlatJointStore<Dim>::visit_fields(joints_, [&r](const char* name, auto& view) {
      view = r.view<std::decay_t<decltype(view)>>(name, std::string("fj_") + name);
    });
    if (joints_.is_joint.extent(0) != static_cast<size_t>(contacts_.count))
      r.fail("the flat joints do not match the contact list");
    auto c = r.group("cracks");
    if (r.integer("capacity") != cracks_.capacity)
      r.fail("crack buffer of " + std::to_string(r.integer("capacity")) + " records, this run has " +
             std::to_string(cracks_.capacity));
    const int count = static_cast<int>(r.integer("count"));
    const auto used = std::make_pair(0, std::min(count, cracks_.capacity));
    copy_to_device(cracks_.count, count);
    r.view_into("step", Kokkos::subview(cracks_.step, used));
    r.view_into("time", Kokkos::subview(cracks_.time, used));
    r.view_into("type", Kokkos::subview(cracks_.type, used));
    r.view_into("position", Kokkos::subview(cracks_.position, used, Kokkos::ALL()));
    r.view_into("where", Kokkos::subview(cracks_.where, used, Kokkos::ALL()));
  }
  if (ae_) {
    auto g = r.group("acoustic_emission");
    ae_->load_checkpoint(r);
  }
  if (membrane_) {
    {
      auto l = r.group("membrane_load");
      std::vector<WallLoad<Dim>> loads;
      load_loads<Dim>(r, loads);
      if (loads.size() != 1) r.fail("the membrane load is not one row");
      membrane_load_ = loads[0];
    }
    auto g = r.group("membrane");
    membrane_->load_checkpoint(r);
  }
  // The loads as the last evaluation's wall sums: the next step's wall work starts from them.
  using Col = WallColumn<Dim>;
  auto sums = Kokkos::create_mirror_view(tallies_.wall_sums);
  for (int w = 0; w < wall_slots(); ++w) {
    const WallLoad<Dim>& load = w < walls_.count ? wall_loads_[w] : membrane_load_;
    double* row = &sums(w * Col::kCount);
    for (int k = 0; k < Dim; ++k) row[Col::kForce + k] = load.force[k];
    row[Col::kNormalForce] = load.normal_force;
    row[Col::kStiffness] = load.stiffness;
    row[Col::kElastic] = load.elastic;
    row[Col::kPower] = load.power;
    row[Col::kDissipated] = 0.0;
  }
  copy_to_device(tallies_.wall_sums, sums);
  loads_on_host_ = true;
  check_state();  // a state that fails its checks is named at its own step, not found in the next
}

// Defined here, instantiated here; the rest of Simulation is instantiated in core/simulation.cpp.
template void Simulation<2>::save_state(StateWriter&) const;
template void Simulation<3>::save_state(StateWriter&) const;
template void Simulation<2>::load_state(StateReader&);
template void Simulation<3>::load_state(StateReader&);

}  // namespace fjdem
