"""The horizontal displacement of the DIC surface (the membrane in 3D) at the end of the
accelerated-cracking stage, unrolled: angle around the axis against height (docs/membrane.md).

    /usr/bin/python3 scripts/report/membrane_field.py RUN.h5 OUT.png
"""
import sys, h5py, numpy as np
import matplotlib; matplotlib.use("Agg")
import matplotlib.pyplot as plt
f = h5py.File(sys.argv[1], "r")
st, d = f["dic_stages"], f["dic_frames"]
k = int(st["frame"][4])                      # nearest the end of stage 5 (accelerated cracking)
o, c = int(d["offset"][k]), int(d["count"][k])
x, u, uh = d["x"][o:o + c], d["u"][o:o + c], d["u_horizontal"][o:o + c]
X = x - u                                    # reference positions
centre = X[:, :2].mean(axis=0)  # the cylinder axis
angle = np.degrees(np.arctan2(X[:, 1] - centre[1], X[:, 0] - centre[0])) % 360
strain = f["dic"]["axial_strain"][int(st["evaluation"][4])]
fig, ax = plt.subplots(figsize=(8, 4.2))
lim = np.percentile(np.abs(uh), 98) * 1e6
sc = ax.scatter(angle, X[:, 2] * 1e3, c=uh * 1e6, cmap="coolwarm", vmin=-lim, vmax=lim, s=28)
ax.set_xlabel("angle around the axis [deg]")
ax.set_ylabel("height [mm]")
ax.set_xlim(0, 360)
ax.set_title("membrane: horizontal displacement at the end of accelerated cracking\n"
             f"(axial strain {100 * strain:.2f} %, DIC frame {k}; sigma3 = 1 MPa)")
fig.colorbar(sc, ax=ax, label="outward horizontal displacement [$\\mu$m]")
fig.tight_layout()
fig.savefig(sys.argv[2], dpi=90)
