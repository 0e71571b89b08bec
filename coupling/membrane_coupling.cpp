#include "coupling/membrane_coupling.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>

#include "core/state_archive.hpp"
#include "core/compat.hpp"
#include "core/errors.hpp"
#include "core/transfer.hpp"

namespace fjdem {

namespace {

// A node on its contact springs is kept at omega dt <= this over a coupling step (the DEM's own
// safety factor, kept below the central-difference limit of 2).
constexpr double kNodeStepSafety = 0.8;

class Stopwatch {
 public:
  explicit Stopwatch(double& total) : total_(total), start_(std::chrono::steady_clock::now()) {}
  ~Stopwatch() {
    compat::fence("membrane stopwatch");
    total_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  }

 private:
  double& total_;
  std::chrono::steady_clock::time_point start_;
};

}  // namespace

template <int Dim>
MembraneCoupling<Dim>::MembraneCoupling(const Membrane<Dim>& membrane, const MembraneCouplingConfig& config)
    : membrane_(membrane), config_(config) {
  if (config_.interval < 1) throw InputError("membrane.coupling_interval must be >= 1");
  membrane_.set_pressure(config_.pressure);
  const auto& mesh = membrane_.mesh();
  const int nodes = mesh.nodes(), facets = membrane_.element_count();
  facets_.nodes = nodes;
  facets_.facets = facets;
  facets_.node_state = Kokkos::View<double**>("membrane_node_state", nodes, 2 * Dim);
  facets_.nodal_force = Kokkos::View<double**>("membrane_nodal_force", nodes, Dim);
  facets_.facet_nodes = Kokkos::View<int**>("membrane_facet_nodes", facets, Dim);
  facets_.facet_edges = Kokkos::View<int**>("membrane_facet_edges", facets, 3);
  facets_.overflow = Kokkos::View<int>("membrane_overflow");
  auto facet_nodes = Kokkos::create_mirror_view(facets_.facet_nodes);
  auto facet_edges = Kokkos::create_mirror_view(facets_.facet_edges);
  std::map<std::pair<int, int>, int> edge_id;
  for (int f = 0; f < facets; ++f) {
    for (int a = 0; a < Dim; ++a) facet_nodes(f, a) = mesh.elements[f][a];
    for (int k = 0; k < 3; ++k) facet_edges(f, k) = -1;
    if (Dim == 3)
      for (int k = 0; k < 3; ++k) {
        const int a = mesh.elements[f][k], b = mesh.elements[f][(k + 1) % Dim];
        const auto key = std::make_pair(std::min(a, b), std::max(a, b));
        facet_edges(f, k) = edge_id.emplace(key, static_cast<int>(edge_id.size())).first->second;
      }
  }
  copy_to_device(facets_.facet_nodes, facet_nodes);  // once, at set-up
  copy_to_device(facets_.facet_edges, facet_edges);
  state_host_ = Kokkos::create_mirror_view(facets_.node_state);
  force_host_ = Kokkos::create_mirror_view(facets_.nodal_force);
  nodal_force_ = Points::Zero(Dim, nodes);
  x_at_coupling_ = membrane_.x();
  rows_.resize(mesh.rows);
  for (int a = 0; a < nodes; ++a) rows_[mesh.row[a]].push_back(a);
}

template <int Dim>
void MembraneCoupling<Dim>::attach(const Particles<Dim>& p, double skin) {
  skin_ = skin;
  auto radius = p.radius;
  double largest = 0.0;
  reduce_to_host("membrane_largest_radius", p.count, KOKKOS_LAMBDA(int i, double& m) {
    if (radius(i) > m) m = radius(i);
  }, Kokkos::Max<double>(largest));
  largest_radius_ = largest;
  mean_radius_ = mean_radius(p);
  x_at_coupling_ = membrane_.x();
  upload();
  rebuild(p);
  gather_due_ = true;
}

template <int Dim>
void MembraneCoupling<Dim>::upload() {
  const auto& x = membrane_.x();
  const double span = pending_dt_;
  for (int a = 0; a < membrane_.node_count(); ++a)
    for (int k = 0; k < Dim; ++k) {
      state_host_(a, k) = x(k, a);
      // The mean velocity over the coupling step: the facets' displacement over it, per second.
      state_host_(a, Dim + k) = span > 0.0 ? (x(k, a) - x_at_coupling_(k, a)) / span : 0.0;
    }
  copy_to_device(facets_.node_state, state_host_);  // the one host->device copy per coupling step
  ++counters_.uploads;
}

template <int Dim>
void MembraneCoupling<Dim>::rebuild(const Particles<Dim>& p) {
  Stopwatch watch(counters_.seconds_rebuild);
  const auto& x = membrane_.x();
  const auto& mesh = membrane_.mesh();
  const int facets = membrane_.element_count();
  const double reach = largest_radius_ + skin_;
  // Boxes of the facets, inflated by the reach; cells at least as large as the largest box.
  std::vector<std::array<double, 3>> lo(facets), hi(facets);
  std::array<double, 3> all_lo{1e300, 1e300, 1e300}, all_hi{-1e300, -1e300, -1e300};
  double box = 0.0;
  for (int f = 0; f < facets; ++f) {
    lo[f] = {0, 0, 0};
    hi[f] = {0, 0, 0};
    for (int k = 0; k < Dim; ++k) {
      double a = 1e300, b = -1e300;
      for (int c = 0; c < Dim; ++c) {
        a = std::min(a, x(k, mesh.elements[f][c]));
        b = std::max(b, x(k, mesh.elements[f][c]));
      }
      lo[f][k] = a - reach;
      hi[f][k] = b + reach;
      box = std::max(box, hi[f][k] - lo[f][k]);
      all_lo[k] = std::min(all_lo[k], lo[f][k]);
      all_hi[k] = std::max(all_hi[k], hi[f][k]);
    }
  }
  FacetGrid grid;
  double extent = 0.0;
  for (int k = 0; k < Dim; ++k) extent = std::max(extent, all_hi[k] - all_lo[k]);
  grid.cell = std::max(box, extent / 128.0);  // at most 128 cells along an axis
  for (int k = 0; k < Dim; ++k) {
    grid.lo[k] = all_lo[k];
    grid.cells[k] = std::max(1, static_cast<int>(std::ceil((all_hi[k] - all_lo[k]) / grid.cell)));
  }
  int cells = 1;
  for (int k = 0; k < Dim; ++k) cells *= grid.cells[k];
  std::vector<std::vector<int>> in_cell(cells);
  for (int f = 0; f < facets; ++f) {
    int from[3] = {0, 0, 0}, to[3] = {0, 0, 0};
    for (int k = 0; k < Dim; ++k) {
      from[k] = std::clamp(static_cast<int>((lo[f][k] - grid.lo[k]) / grid.cell), 0, grid.cells[k] - 1);
      to[k] = std::clamp(static_cast<int>((hi[f][k] - grid.lo[k]) / grid.cell), 0, grid.cells[k] - 1);
    }
    for (int c2 = from[2]; c2 <= to[2]; ++c2)
      for (int c1 = from[1]; c1 <= to[1]; ++c1)
        for (int c0 = from[0]; c0 <= to[0]; ++c0)
          in_cell[c0 + grid.cells[0] * (c1 + grid.cells[1] * c2)].push_back(f);
  }
  Kokkos::View<int*> cell_start("membrane_cell_start", cells + 1);
  auto start_host = Kokkos::create_mirror_view(cell_start);
  start_host(0) = 0;
  for (int c = 0; c < cells; ++c) start_host(c + 1) = start_host(c) + static_cast<int>(in_cell[c].size());
  Kokkos::View<int*> cell_facets("membrane_cell_facets", start_host(cells));
  auto facets_host = Kokkos::create_mirror_view(cell_facets);
  for (int c = 0; c < cells; ++c)
    for (size_t s = 0; s < in_cell[c].size(); ++s) facets_host(start_host(c) + s) = in_cell[c][s];
  copy_to_device(cell_start, start_host);
  copy_to_device(cell_facets, facets_host);
  facets_.grid = grid;
  facets_.cell_start = cell_start;
  facets_.cell_facets = cell_facets;
  counters_.rebuild_copies += 2 + build_facet_candidates(p, facets_, skin_);
  ++counters_.rebuilds;
  x_at_rebuild_ = x;
}

template <int Dim>
void MembraneCoupling<Dim>::advance(const Particles<Dim>& p, const WallSet<Dim>& walls, double dt,
                                    bool particles_rebuilt) {
  pending_dt_ += dt;
  if (++steps_since_coupling_ >= config_.interval) {
    {
      Stopwatch watch(counters_.seconds_fem);
      std::array<typename Membrane<Dim>::Point, 2> platen_velocity;
      for (int r = 0; r < 2; ++r) {
        platen_velocity[r].setZero();
        if (r < walls.count)
          for (int k = 0; k < Dim; ++k) platen_velocity[r](k) = walls.wall[r].velocity[k];
      }
      x_at_coupling_ = membrane_.x();
      counters_.substeps += membrane_.advance(pending_dt_, nodal_force_, platen_velocity);
    }
    {
      Stopwatch watch(counters_.seconds_exchange);
      upload();
    }
    ++counters_.coupling_steps;
    gather_due_ = true;
    pending_dt_ = 0.0;
    steps_since_coupling_ = 0;
    double drift = 0.0;
    for (int a = 0; a < membrane_.node_count(); ++a)
      drift = std::max(drift, (membrane_.x().col(a) - x_at_rebuild_.col(a)).norm());
    // Particles and nodes each move less than half the skin between rebuilds, so no facet comes
    // within reach unseen (the candidates reach r + skin).
    particles_rebuilt |= drift > 0.5 * skin_;
  }
  if (particles_rebuilt) rebuild(p);
}

template <int Dim>
void MembraneCoupling<Dim>::add_forces(const Particles<Dim>& p, const ContactLaw& law, double dt,
                                       const WallPartials& partials, int slot) {
  {
    Stopwatch watch(counters_.seconds_contact);
    add_membrane_forces(p, facets_, law, config_.contact_stiffness, config_.friction, dt, partials, slot);
  }
  if (!gather_due_) return;
  Stopwatch watch(counters_.seconds_exchange);
  gather_nodal_forces(facets_);
  copy_to_host(force_host_, facets_.nodal_force);  // the one device->host copy per coupling step
  ++counters_.downloads;
  for (int a = 0; a < membrane_.node_count(); ++a)
    for (int k = 0; k < Dim; ++k) nodal_force_(k, a) = force_host_(a, k);
  gather_due_ = false;
}

template <int Dim>
double MembraneCoupling<Dim>::particle_critical_time_step(const Particles<Dim>& p, const ContactStore<Dim>& s,
                                                          const WallSet<Dim>& walls, const ContactLaw& law,
                                                          double reach) const {
  return membrane_critical_time_step(p, s, walls, law, reach, facets_, config_.contact_stiffness);
}

template <int Dim>
void MembraneCoupling<Dim>::set_time_step(double dt, const ContactLaw& law) {
  // Stiffness on a node: one contact per particle footprint in its tributary area (pi r^2 in
  // 3D, 2 r along a 2D bar), at least one, each with its full stiffness (weights <= 1).
  const double r = mean_radius_;
  const double kn = config_.contact_stiffness > 0 ? config_.contact_stiffness : wall_normal_stiffness<Dim>(r, law);
  const Eigen::VectorXd area = membrane_.nodal_area();
  const double footprint = Dim == 3 ? kPi * r * r : 2.0 * r;
  const double step = config_.interval * dt / kNodeStepSafety;
  Eigen::VectorXd stiffness(area.size()), required(area.size());
  for (int a = 0; a < area.size(); ++a) {
    stiffness(a) = kn * std::max(1.0, area(a) / footprint);
    required(a) = stiffness(a) * step * step;
  }
  membrane_.raise_masses(required);
  double omega = 1e300, scale = 1.0;
  for (int a = 0; a < area.size(); ++a) {
    omega = std::min(omega, std::sqrt(stiffness(a) / membrane_.mass()(a)));
    scale = std::max(scale, membrane_.mass()(a) / membrane_.physical_mass()(a));
  }
  membrane_.set_damping_coefficient(2.0 * membrane_.material().damping * omega);
  counters_.mass_scale = scale;
}

template <int Dim>
void MembraneCoupling<Dim>::save_checkpoint(StateWriter& w) const {
  {
    auto g = w.group("fem");
    membrane_.save_checkpoint(w);
  }
  // The lists as they are, not rebuilt: a rebuild at the restart would see other positions.
  const auto& m = facets_;
  w.view("node_state", m.node_state);
  w.records("grid", std::vector<FacetGrid>{m.grid});
  w.view("cell_start", m.cell_start);
  w.view("cell_facets", m.cell_facets);
  w.view("candidate_count", m.candidate_count);
  w.view("candidate", m.candidate);
  w.view("shear", m.shear);
  w.view("node_start", m.node_start);
  w.view("node_entries", m.node_entries);
  w.values("nodal_force", nodal_force_.data(), nodal_force_.size());
  w.values("x_at_rebuild", x_at_rebuild_.data(), x_at_rebuild_.size());
  w.values("x_at_coupling", x_at_coupling_.data(), x_at_coupling_.size());
  w.records("counters", std::vector<MembraneCounters>{counters_});
  w.value("pending_dt", pending_dt_);
  w.value("steps_since_coupling", steps_since_coupling_);
  w.value("gather_due", gather_due_);
}

template <int Dim>
void MembraneCoupling<Dim>::load_checkpoint(StateReader& r) {
  {
    auto g = r.group("fem");
    membrane_.load_checkpoint(r);
  }
  auto& m = facets_;
  r.view_into("node_state", m.node_state);
  const auto grid = r.records<FacetGrid>("grid");
  if (grid.size() != 1) r.fail("the membrane's facet grid is not one record");
  m.grid = grid[0];
  m.cell_start = r.view<Kokkos::View<int*>>("cell_start", "membrane_cell_start");
  m.cell_facets = r.view<Kokkos::View<int*>>("cell_facets", "membrane_cell_facets");
  r.view_into("candidate_count", m.candidate_count);
  r.view_into("candidate", m.candidate);
  r.view_into("shear", m.shear);
  r.view_into("node_start", m.node_start);
  m.node_entries = r.view<Kokkos::View<int*>>("node_entries", "membrane_node_entries");
  r.values_into("nodal_force", nodal_force_.data(), nodal_force_.size());
  x_at_rebuild_.resize(Dim, membrane_.node_count());
  r.values_into("x_at_rebuild", x_at_rebuild_.data(), x_at_rebuild_.size());
  r.values_into("x_at_coupling", x_at_coupling_.data(), x_at_coupling_.size());
  const auto counters = r.records<MembraneCounters>("counters");
  if (counters.size() != 1) r.fail("the membrane's counters are not one record");
  counters_ = counters[0];
  pending_dt_ = r.real("pending_dt");
  steps_since_coupling_ = static_cast<int>(r.integer("steps_since_coupling"));
  gather_due_ = r.flag("gather_due");
}

template <int Dim>
double MembraneCoupling<Dim>::cross_section() const {
  const auto& x = membrane_.x();
  double sum = 0.0;
  for (const auto& row : rows_) {
    if constexpr (Dim == 3) {
      double area = 0.0;  // shoelace over the closed row
      for (size_t j = 0; j < row.size(); ++j) {
        const int a = row[j], b = row[(j + 1) % row.size()];
        area += x(0, a) * x(1, b) - x(0, b) * x(1, a);
      }
      sum += 0.5 * std::fabs(area);
    } else {
      sum += std::fabs(x(0, row.back()) - x(0, row.front()));
    }
  }
  return sum / rows_.size();
}

template <int Dim>
double MembraneCoupling<Dim>::lateral_area() const {
  double sum = 0.0;
  for (int e = 0; e < membrane_.element_count(); ++e) sum += membrane_.element_area(e);
  return sum;
}

template class MembraneCoupling<2>;
template class MembraneCoupling<3>;

}  // namespace fjdem
