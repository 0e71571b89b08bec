# Yade side of the peer comparison (bench/compare/README.md): a bonded uniaxial compression test
# with JCFpm (Scholtes & Donze 2012), timed over a fixed number of loading steps.
#
#   yade -j2 -n -x bench/compare/yade_ucs.py --h5 PACK.h5 --steps 1000 --dt 1.2e-7
#   yade -j1 -n -x bench/compare/yade_ucs.py --n 8000 --steps 500      (own lattice packing)
#
# --h5 reads the sphere packing of an fjdem pack file (/specimen/x, /specimen/radius, h5py), so
# both codes start from the very same spheres; without it a randomly perturbed FCC lattice of roughly
# --n spheres in a cylinder is generated here. Packing and the first (bonding) step are not timed:
# only O.run(steps, True) is, with time.time(). The last line is machine-readable:
#   RESULT yade N=... steps=... seconds=... particle_steps_per_s=... threads=...
#          interactions_per_particle=... bonds_per_particle=...
import argparse
import math
import random
import sys
import time

from yade import utils  # noqa: F401  (yade's builtins: O, JCFpmMat, engines, ...)

parser = argparse.ArgumentParser(prog="yade_ucs.py")
parser.add_argument("--h5", default="", help="fjdem pack file to take the spheres from")
parser.add_argument("--n", type=int, default=8000, help="spheres of the built-in lattice packing")
parser.add_argument("--steps", type=int, default=1000, help="timed loading steps")
parser.add_argument("--warmup", type=int, default=20, help="untimed steps after the bonding step")
parser.add_argument("--dt", type=float, default=0.0, help="time step [s]; 0: 0.5 x PWaveTimeStep")
parser.add_argument("--factor", type=float, default=1.2,
                    help="interactionDetectionFactor = aabbEnlargeFactor of the bonding step")
parser.add_argument("--speed", type=float, default=0.05, help="platen speed [m/s], each platen")
parser.add_argument("--damping", type=float, default=0.5, help="NewtonIntegrator local damping")
args = parser.parse_args(sys.argv[1:])

# Micro-parameters: those of scenes/ucs_3d_redbed.toml mapped onto JCFpm. JCFpm's normal stiffness
# is kn = 2 E R1 R2 / (R1 + R2) (E R for equal spheres), fjdem's kn = E* pi (lambda Rmin)^2 / (R1 + R2)
# (E* pi lambda^2 R / 2 for equal spheres): young = E* pi lambda^2 / 2 gives the same kn. JCFpm's
# "poisson" is ks / kn. Bond strengths are stresses on pi Rmin^2 in JCFpm (on the joint area
# pi (lambda Rmin)^2 in fjdem): the specimens are not calibrated to each other, only the stiffness
# (hence the time step) is matched.
E_STAR, KAPPA, LAMBDA, DENSITY = 2.5e9, 1.2, 0.5774, 2500.0
YOUNG = E_STAR * math.pi * LAMBDA ** 2 / 2.0

rock = O.materials.append(JCFpmMat(type=1, young=YOUNG, poisson=1.0 / KAPPA, density=DENSITY,
                                   frictionAngle=math.atan(0.3), tensileStrength=26e6,
                                   cohesion=40e6, label="rock"))
platen_mat = O.materials.append(JCFpmMat(type=0, young=YOUNG, poisson=1.0 / KAPPA, density=DENSITY,
                                         frictionAngle=0.0, label="platen"))


def fjdem_spheres(path):
    import h5py
    with h5py.File(path, "r") as f:
        x = f["/specimen/x"][()]
        r = f["/specimen/radius"][()]
    if x.shape[1] != 3:
        raise SystemExit("%s: not a 3D specimen" % path)
    return [((float(p[0]), float(p[1]), float(p[2])), float(q)) for p, q in zip(x, r)]


def lattice_spheres(n, mean_radius=0.81e-3, aspect=2.0, seed=1):
    # FCC lattice (spacing 2 R, every sphere touching 12 neighbours) in a cylinder of height
    # aspect x diameter holding about n spheres, radii 0.95-1.0 R, positions perturbed by 1% R.
    rng = random.Random(seed)
    volume = n * (4.0 / 3.0 * math.pi * mean_radius ** 3) / 0.74
    diameter = (4.0 * volume / (math.pi * aspect)) ** (1.0 / 3.0)
    height = aspect * diameter
    a = 2.0 * math.sqrt(2.0) * mean_radius  # cubic cell of the FCC lattice
    basis = [(0, 0, 0), (0.5, 0.5, 0), (0.5, 0, 0.5), (0, 0.5, 0.5)]
    m = int(diameter / a) + 2
    spheres = []
    for i in range(-m, m + 1):
        for j in range(-m, m + 1):
            for k in range(0, int(height / a) + 1):
                for b in basis:
                    x, y, z = (i + b[0]) * a, (j + b[1]) * a, (k + b[2]) * a + mean_radius
                    if x * x + y * y > (0.5 * diameter - mean_radius) ** 2 or z > height - mean_radius:
                        continue
                    d = 0.01 * mean_radius
                    spheres.append(((x + rng.uniform(-d, d), y + rng.uniform(-d, d), z + rng.uniform(-d, d)),
                                    mean_radius * rng.uniform(0.95, 1.0)))
    return spheres


spheres = fjdem_spheres(args.h5) if args.h5 else lattice_spheres(args.n)
ids = O.bodies.append([sphere(c, r, material=rock) for c, r in spheres])
n = len(ids)
zmin = min(c[2] - r for c, r in spheres)
zmax = max(c[2] + r for c, r in spheres)
xs = [c[0] for c, _ in spheres]
ys = [c[1] for c, _ in spheres]
area = math.pi * (0.25 * ((max(xs) - min(xs)) + (max(ys) - min(ys))) + sum(r for _, r in spheres) / n) ** 2
bottom = O.bodies.append(utils.wall(zmin, axis=2, sense=1, material=platen_mat))
top = O.bodies.append(utils.wall(zmax, axis=2, sense=-1, material=platen_mat))
O.bodies[bottom].state.vel = Vector3(0, 0, args.speed)
O.bodies[top].state.vel = Vector3(0, 0, -args.speed)

O.engines = [
    ForceResetter(),
    InsertionSortCollider([Bo1_Sphere_Aabb(aabbEnlargeFactor=args.factor, label="saabb"), Bo1_Wall_Aabb()]),
    InteractionLoop(
        [Ig2_Sphere_Sphere_ScGeom(interactionDetectionFactor=args.factor, label="ssgeom"),
         Ig2_Wall_Sphere_ScGeom()],
        [Ip2_JCFpmMat_JCFpmMat_JCFpmPhys(cohesiveTresholdIteration=1)],
        [Law2_ScGeom_JCFpmPhys_JointedCohesiveFrictionalPM(recordCracks=False)],
    ),
    NewtonIntegrator(damping=args.damping, label="newton"),
]
O.dt = args.dt if args.dt > 0 else 0.5 * utils.PWaveTimeStep()

# Bonding step: every pair within factor x (R1 + R2) becomes a cohesive JCFpm bond; then the
# detection goes back to touching spheres (Yade's JCFpm examples), bonds persist until they break.
O.step()
saabb.aabbEnlargeFactor = 1.0
ssgeom.interactionDetectionFactor = 1.0
O.run(args.warmup, True)


def counts():
    real = bonds = 0
    for i in O.interactions:
        if not i.isReal or i.id1 in (bottom, top) or i.id2 in (bottom, top):
            continue
        real += 1
        if i.phys.isCohesive:
            bonds += 1
    return real, bonds


real0, bonds0 = counts()
t0 = time.time()
O.run(args.steps, True)
seconds = time.time() - t0
real1, bonds1 = counts()
stress = 0.5 * (O.forces.f(top)[2] - O.forces.f(bottom)[2]) / area  # compression > 0
strain = 2.0 * args.speed * O.time / (zmax - zmin)
print("yade %s: %d spheres, %d timed steps in %.3f s, dt %.4g s, %d threads" %
      (version, n, args.steps, seconds, O.dt, O.numThreads))
print("  sphere-sphere interactions per sphere %.2f -> %.2f, bonds %.2f -> %.2f" %
      (2.0 * real0 / n, 2.0 * real1 / n, 2.0 * bonds0 / n, 2.0 * bonds1 / n))
print("  axial strain %.3g, platen stress %.3g MPa" % (strain, stress / 1e6))
print("RESULT yade N=%d steps=%d seconds=%.4f particle_steps_per_s=%.6g threads=%d "
      "interactions_per_particle=%.3f bonds_per_particle=%.3f dt=%.4g" %
      (n, args.steps, seconds, n * args.steps / seconds, O.numThreads,
       (real0 + real1) / float(n), (bonds0 + bonds1) / float(n), O.dt))
sys.stdout.flush()
