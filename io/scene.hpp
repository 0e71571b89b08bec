// The scene: everything a run needs, with defaults. SI units. Parsed from TOML by
// parse_scene(); every key and its unit is documented in docs/scene.md.
#pragma once
#include <array>
#include <cstdint>
#include <map>
#include <string>
#include <utility>
#include <vector>

namespace fjdem {

struct SpecimenParams {
  std::string shape = "rectangle";  // 2D: rectangle; 3D: cylinder | prism
  double width = 0.05;              // m (cylinder: diameter)
  double depth = 0.05;              // m (prism only)
  double height = 0.10;             // m, along the loading axis (y in 2D, z in 3D)
  double mean_radius = 0.42e-3;     // m
  double radius_ratio = 1.66;       // Rmax / Rmin
  double porosity = 0.16;           // target, 1 - solid volume / box volume
  double initial_radius_scale = 0.5;  // radii at insertion, fraction of final
  int expansion_steps = 4000;       // steps over which radii grow to final
  int max_relax_steps = 40000;      // relaxation after growth
  double relax_force_ratio = 1e-3;  // stop when mean unbalanced / mean contact force is below
  double locked_in_stress = 1e5;    // Pa, walls servo to this isotropic stress while relaxing; 0 = fixed walls
  double packing_modulus = 0.0;     // Pa, E* of the packing's contacts; 0 = material.effective_modulus
  bool remove_floaters = false;
  std::string load_from;            // an HDF5 file with a packed specimen to reuse
};

struct MaterialParams {
  double density = 2500.0;            // kg/m^3
  double effective_modulus = 1.0e9;   // Pa, E* of the contact stiffness kn = E*/L per area
  double stiffness_ratio = 1.2;       // kappa = kn/ks
  double friction = 0.3;              // mu of unbonded contacts
  double radius_multiplier = 0.5774;  // lambda: interface radius = lambda * min(Ra, Rb)
};

// Flat joints (spec: flat-joint.md), installed after packing when enabled.
struct FlatJointParams {
  bool enabled = false;
  int elements = 8;               // 2D: elements along the segment
  int rings = 2, sectors = 4;     // 3D: rings x sectors of the disk
  double tensile_strength = 6e6;  // Pa, sigma_t
  double cohesion = 12e6;         // Pa, c
  double friction_angle = 20.0;   // degrees, phi_b
  double bonded_fraction = 1.0;   // phi_B
  double gap = 0.0;               // m, g0 of the elements of unbonded joints
  std::string unbonded = "gapped";  // gapped | slit
  // joint: each joint is bonded with probability phi_B (spec); element: each element of every
  // joint is, so that no joint is wholly unbonded and the bonded network cannot fall apart
  std::string bonding = "joint";
  double installation_gap = 0.8;  // gi, as a fraction of the smallest particle radius
  bool twist = false;             // resist twist (3D)
};

struct DampingParams {
  double local = 0.7;    // Cundall local damping coefficient alpha
  double viscous = 0.0;  // critical damping ratio of contact dashpots
};

struct TimeParams {
  double safety = 0.8;   // dt = safety * critical
  double dt = 0.0;       // s; 0 = automatic
  bool force_dt = false; // allow a fixed dt above the critical one
  std::array<double, 3> gravity{0.0, 0.0, 0.0};  // m/s^2 (only the first `dimension` used)
};

struct WallParams {
  double platen_friction = 0.0;   // mu between particles and platens
  double lateral_friction = 0.0;  // mu between particles and lateral / cylindrical walls
};

struct LoadingParams {
  std::string mode = "none";          // none | uniaxial | triaxial
  double confining_stress = 0.0;      // Pa, sigma3 (triaxial)
  double platen_speed = 0.05;         // m/s, each platen moves toward the centre at this speed (adaptive: at most)
  std::string platen_control = "constant";  // constant | adaptive (a servo on the crack rate, lab/platen_servo.hpp)
  double min_platen_speed = 0.005;    // m/s, adaptive: the slowest the servo goes
  double target_crack_rate = 3e-4;   // adaptive: bonds broken per bond and per crossing time the servo allows
  double max_axial_strain = 0.02;     // stop here at the latest
  double stop_fraction = 0.7;         // stop after the peak when stress < fraction * peak
  double confinement_tolerance = 0.01;  // isotropic stage ends when |sigma - sigma3| < tol*sigma3
  int max_confinement_steps = 200000;
  double servo_gain = 0.5;            // fraction of the PFC servo gain (stable below 1)
  double quasi_static_limit = 0.01;   // warn when the unbalanced-force ratio exceeds it
  std::string lateral = "servo";      // servo (lateral walls) | membrane (the FEM membrane, [membrane])
  double compaction_strain = 0.0;     // end of the compaction stage as the laboratory saw it; 0 = detected
};

struct OutputParams {
  std::string file = "fjdem_run.h5";
  int sample_interval = 200;       // steps between time-series rows
  int frame_interval = 0;          // steps between particle frames; 0 = first and last only
  double progress_interval = 0.5;  // s between progress-line updates on a terminal
};

// Checkpoints (docs/checkpoint.md). SIGINT and SIGTERM write one whatever these say.
struct CheckpointParams {
  int interval_steps = 0;         // steps between checkpoints; 0 = none by step count
  double interval_minutes = 0.0;  // wall-clock minutes between checkpoints; 0 = none by time
  std::string file;               // "" = beside the output: RUN.h5 -> RUN.ckpt.h5
};

// Fault detection (docs/checkpoint.md, Faults).
struct FaultParams {
  int check_interval = 10;              // steps between scans for NaN/Inf, escapes and blow-ups
  double kinetic_energy_factor = 10.0;  // blow-up: kinetic energy above this x the energy put in
  double energy_error_limit = 0.5;      // unstable: energy-balance residual above this x the energy put in; 0 = off
};

// Fabric and contact-force anisotropy (docs/fabric.md): nothing is computed when not enabled.
struct FabricParams {
  bool enabled = false;
  int interval = 1;     // time-series samples between rows of the fabric table
  int rose_bins = 36;   // 2D: bins over [0, pi); 3D: beta bins over [0, 2 pi), rose_bins / 4 theta bins
};

// Acoustic emission from the flat-joint cracks (docs/acoustic-emission.md): moment-tensor events,
// nothing computed or allocated when not enabled.
struct AcousticEmissionParams {
  bool enabled = false;
  double merge_radius_factor = 6.0;  // r_merge = factor x the larger radius of the crack's particles
  std::string duration = "steps";    // steps | s_wave: the event window after its last crack
  int duration_steps = 40;           // window in steps (duration = steps)
  int event_capacity = 1024;         // events held on the device at once
  double tensile_threshold = 30.0;   // R-value above which a source is tensile
  double compressive_threshold = -30.0;  // R-value below which a source is compressive
  double magnitude_bin = 0.1;        // Delta M of the magnitude histogram and the b-value
  int window_events = 200;           // events (>= Mc) per window of the sliding b-value
};

// The FEM membrane around the specimen (docs/membrane.md): replaces the lateral walls in the
// loading stages and carries the confining pressure; nothing exists when not enabled.
struct MembraneParams {
  bool enabled = false;
  double thickness = 0.5e-3;      // m
  double modulus = 1.5e6;         // Pa
  double poisson = 0.45;
  double density = 1100.0;        // kg/m^3
  double edge_length = 0.0;       // m, of the elements; 0 = 5 mean radii (2.5 diameters)
  double damping = 0.2;           // mass-proportional, fraction of critical at a node's contact frequency
  int coupling_interval = 1;      // DEM steps per coupling step
  double contact_stiffness = 0.0; // N/m of particle-facet contacts; 0 = that of a rigid wall
};

// Virtual DIC (docs/membrane.md): strain maps and the strain-variance series S(axial strain).
struct DicParams {
  bool enabled = false;
  std::string scalar = "max_shear";  // axial | hoop | lateral | max_shear | equivalent
  double spacing = 0.0;              // m, grid spacing (2D, 3D without membrane); 0 = 6 mean radii
  double window = 0.0;               // m, window radius around a grid point; 0 = the spacing
  int interval = 0;                  // steps between evaluations; 0 = output.sample_interval
  int field_interval = 1;            // evaluations between written field frames
};

// The most particles a specimen may have (fjdem check refuses more from the drawn radii' expected volume).
constexpr double kMaxParticles = 5e7;

struct Scene {
  std::string title;
  int dimension = 2;
  std::uint64_t seed = 1;
  SpecimenParams specimen;
  MaterialParams material;
  FlatJointParams flat_joint;
  DampingParams damping;
  TimeParams time;
  WallParams walls;
  LoadingParams loading;
  OutputParams output;
  CheckpointParams checkpoint;
  FaultParams faults;
  MembraneParams membrane;
  DicParams dic;
  FabricParams fabric;
  AcousticEmissionParams acoustic_emission;

  std::string source_text;  // the scene file as given
  std::string source_name;  // its path
  std::vector<std::string> overrides;         // --set key=value, in order
  std::vector<std::string> override_sources;  // where each came from: --set, --series, --set-file FILE

  // The keys the scene file or the command line gave: where ("scene.toml:12", "--set") and the
  // value as written, so that a check made after parsing blames what the user wrote.
  struct Given {
    std::string where;
    std::string text;
  };
  std::map<std::string, Given> given;
};

// Reads a scene: text (TOML) plus "key=value" overrides (TOML values, e.g.
// "loading.confining_stress=3e6", "specimen.shape=\"cylinder\""). Throws InputError naming the
// key, its line, the value and what is allowed. `sources` names where each override came from
// (default: --set).
Scene parse_scene(const std::string& text, const std::string& source_name,
                  const std::vector<std::string>& overrides = {}, const std::vector<std::string>& sources = {});
Scene load_scene(const std::string& path, const std::vector<std::string>& overrides = {},
                 const std::vector<std::string>& sources = {});

// The same scene with one more override from `source` ("--series").
Scene with_override(const Scene& scene, const std::string& override_text, const std::string& source);

// A check across keys failed: "WHERE: KEY = VALUE: MESSAGE (OTHER = VALUE, WHERE)", where WHERE is
// the line or option that gave the key, or "default"; `other` may be empty.
[[noreturn]] void fail_key(const Scene& scene, const std::string& key, const std::string& message,
                           const std::string& other = "");

// One key of the scene's key table, for tools and tests that walk every key.
struct SceneKeyInfo {
  std::string name;     // "section.key"
  std::string type;     // number | integer | boolean | string | array
  double lo, hi;        // allowed interval of a number key (-inf, inf when any)
  bool lo_open, hi_open;
  std::string unit;     // of a number key, or ""
  std::string choices;  // of a string key: "a|b|c", or "" for any string
  bool non_empty;       // a string key that must not be empty
};
std::vector<SceneKeyInfo> scene_keys();

// Every key as "section.key = value" lines (resolved parameters, for the output file).
std::vector<std::pair<std::string, std::string>> resolved_parameters(const Scene& scene);

}  // namespace fjdem
