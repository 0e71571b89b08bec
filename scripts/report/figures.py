"""The report's figures. Each function draws one PNG from a Run and returns its caption, or
raises Skip with the reason when the run lacks the data (docs/report.md)."""
import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import EllipseCollection  # noqa: E402
from matplotlib.patches import Patch, Rectangle  # noqa: E402
from matplotlib.transforms import blended_transform_factory  # noqa: E402

import seismology  # noqa: E402
from whole_process import RATE_STRAIN  # noqa: E402

plt.rcParams.update({"font.size": 9, "axes.titlesize": 9, "legend.fontsize": 8, "figure.dpi": 110,
                     "savefig.dpi": 110, "axes.grid": False})

# Light colours for the six damage stages, darker towards failure.
STAGE_COLOURS = ["#e8e8e8", "#ddeeff", "#c6e0f7", "#acd0f0", "#fde9a9", "#f8c4bd"]
TENSION, SHEAR = "#1f77b4", "#d62728"
SOURCE_TYPES = {1: ("tensile", "#1f77b4"), 2: ("shear", "#7f7f7f"), 3: ("compressive", "#d62728")}


class Skip(Exception):
    """The run has no data for this figure; the message says why."""


def _save(fig, path):
    fig.savefig(path)
    plt.close(fig)


def shade_stages(ax, stages, label=True):
    """Damage stages as vertical bands over axial strain in %, numbered along the top."""
    top = blended_transform_factory(ax.transData, ax.transAxes)
    for s in stages:
        lo, hi = 100 * s["strain_from"], 100 * s["strain_to"]
        ax.axvspan(lo, hi, color=STAGE_COLOURS[(s["number"] - 1) % 6], lw=0, zorder=0)
        if label and hi > lo:
            # Above the top spine, clear of the curves and legends inside.
            ax.text(0.5 * (lo + hi), 1.005, str(s["number"]), transform=top, ha="center", va="bottom", fontsize=8,
                    color="#444444", clip_on=False)


def stage_legend(fig, stages):
    """One legend of the stage colours under the axes."""
    if not stages:
        return
    handles = [Patch(color=STAGE_COLOURS[(s["number"] - 1) % 6], label="%d %s" % (s["number"], s["name"]))
               for s in stages]
    fig.legend(handles=handles, loc="lower center", bbox_to_anchor=(0.5, 0.0), ncol=3, frameon=False, fontsize=7.5,
               title="damage stages (docs/damage-stages.md)", title_fontsize=7.5, borderaxespad=0.3)


def _figure(stages, twin=False, width=6.4, height=4.4):
    fig, ax = plt.subplots(figsize=(width, height))
    fig.subplots_adjust(left=0.11, right=0.87 if twin else 0.96, top=0.9, bottom=0.26 if stages else 0.12)
    return fig, ax


def _loading(run):
    ts = run.loading_series()
    if ts is None or len(ts["axial_strain"]) < 2:
        raise Skip("no loading stage in /time_series")
    return ts


def stress_strain(run, path):
    ts = _loading(run)
    stages = run.stages()
    fig, ax = _figure(stages, twin=True)
    right = ax.twinx()
    shade_stages(right, stages)  # on the axes behind, so the counts drawn there stay visible
    strain = 100 * ts["axial_strain"]
    ax.plot(strain, ts["deviator_stress"] / 1e6, color="black", lw=1.4, label="deviator stress")
    analysis = run.curve_analysis()
    if analysis and analysis["valid"] > 0:
        ax.plot(100 * analysis["strain_at_peak"], analysis["peak_deviator"] / 1e6, "v", color="black", ms=6,
                label="peak %.2f MPa" % (analysis["peak_deviator"] / 1e6))
        for key, marker, name in (("crack_initiation_stress", "o", "crack initiation"),
                                  ("crack_damage_stress", "s", "crack damage")):
            q = analysis[key]
            k = int(np.argmax(ts["deviator_stress"] >= q - 1e-9 * abs(q)))
            ax.plot(strain[k], q / 1e6, marker, mfc="white", mec="black", ms=5,
                    label="%s %.2f MPa" % (name, q / 1e6))
    ax.set_xlabel("axial strain [%]")
    ax.set_ylabel("deviator stress $\\sigma_1 - \\sigma_3$ [MPa]")
    ax.set_xlim(strain.min(), strain.max())
    ax.set_ylim(bottom=0)

    tension = ts["tension_cracks"] - ts["tension_cracks"][0]
    shear = ts["shear_cracks"] - ts["shear_cracks"][0]
    right.plot(strain, tension, color=TENSION, ls="--", lw=1.1, label="tension cracks")
    right.plot(strain, shear, color=SHEAR, ls="--", lw=1.1, label="shear cracks")
    ae = run.table("ae_events")
    caption_ae = ""
    if ae is not None:
        eps = ae["axial_strain"][np.isfinite(ae["axial_strain"])]
        eps.sort()
        right.step(100 * eps, np.arange(1, len(eps) + 1), where="post", color="#2ca02c", lw=1.1, label="AE events")
        caption_ae = " and acoustic-emission events"
    right.set_ylabel("cumulative count (from the start of loading)")
    right.set_ylim(bottom=0)
    lines = ax.get_legend_handles_labels()
    more = right.get_legend_handles_labels()
    ax.legend(lines[0] + more[0], lines[1] + more[1], loc="upper left", framealpha=0.9)
    ax.set_zorder(right.get_zorder() + 1)  # the stress curve and legend above the counts
    ax.patch.set_visible(False)
    ax.set_title("Stress-strain curve and micro-cracking", pad=14)
    stage_legend(fig, stages)
    _save(fig, path)
    return "Deviator stress against axial strain with the damage stages shaded; cumulative micro-cracks" + \
        caption_ae + " on the right axis."


def volumetric_strain(run, path):
    ts = _loading(run)
    stages = run.stages()
    fig, ax = _figure(stages)
    shade_stages(ax, stages)
    strain = 100 * ts["axial_strain"]
    ax.plot(strain, 100 * ts["volumetric_strain"], color="black", lw=1.4, label="volumetric strain")
    ax.plot(strain, 100 * ts["lateral_strain"], color="#9467bd", lw=1.1, ls="--", label="lateral strain")
    k = int(np.argmax(ts["volumetric_strain"]))
    ax.plot(strain[k], 100 * ts["volumetric_strain"][k], "s", mfc="white", mec="black", ms=5,
            label="volumetric reversal")
    ax.axhline(0, color="#888888", lw=0.6)
    ax.set_xlim(strain.min(), strain.max())
    ax.set_xlabel("axial strain [%]")
    ax.set_ylabel("strain [%] (compression > 0)")
    ax.legend(loc="lower left", framealpha=0.9)
    ax.set_title("Volumetric and lateral strain", pad=14)
    stage_legend(fig, stages)
    _save(fig, path)
    return "Volumetric strain (compaction positive) and lateral strain against axial strain; the reversal of " \
        "volumetric strain marks crack damage."


def _ae(run, minimum=1):
    ae = run.table("ae_events")
    if ae is None:
        raise Skip("no /ae_events (acoustic emission off: acoustic_emission.enabled)")
    finite = np.isfinite(ae["mw"])
    if finite.sum() < minimum:
        raise Skip("fewer than %d AE events with a magnitude" % minimum)
    return ae, finite


def _b_values(run):
    """fjdem's AE statistics of the run (seismology.BValues), or Skip saying why there are none."""
    b = seismology.BValues(run)
    if b.missing:
        raise Skip(b.missing)
    return b


def _gutenberg_richter_line(ax, estimate, top, colour, style):
    """log10 N(>= M) = a - b M from Mc up, labelled with its window, estimator and uncertainty."""
    if estimate is None or not math.isfinite(estimate["b"]):
        return
    mm = np.linspace(estimate["mc"], top, 20)
    error = "$\\pm$ %.2f (Shi-Bolt)" % estimate["b_error"] if math.isfinite(estimate["b_error"]) else \
        "(no error estimate)"
    ax.semilogy(mm, 10 ** (estimate["a"] - estimate["b"] * mm), color=colour, ls=style, lw=1.4,
                label="%s:\nb = %.2f %s" % (seismology.window_and_estimator(estimate), estimate["b"], error))


def magnitudes(run, path):
    b = _b_values(run)
    h = b.magnitudes
    if h is None or h["cumulative"][0] < 5:
        raise Skip("fewer than 5 AE events with a magnitude")
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    fig.subplots_adjust(left=0.11, right=0.97, top=0.92, bottom=0.12)
    ax.bar(h["magnitude"], h["count"], width=b.bin * 0.9, color="#aec7e8", label="events per %.2g bin" % b.bin)
    ax.semilogy(h["magnitude"], h["cumulative"], "o", color="black", ms=3.5, label="cumulative N(>= M)")
    whole = b.estimate(seismology.MAX_LIKELIHOOD, seismology.WHOLE_CATALOGUE)
    _gutenberg_richter_line(ax, whole, h["magnitude"].max(), "#d62728", "-")
    _gutenberg_richter_line(ax, b.estimate(seismology.LEAST_SQUARES, seismology.WHOLE_CATALOGUE),
                            h["magnitude"].max(), "#555555", "--")
    if whole is not None and math.isfinite(whole["mc"]):
        ax.axvline(whole["mc"], color="#888888", ls=":", lw=1, label="Mc = %.2f (maximum curvature)" % whole["mc"])
    ax.set_xlabel("moment magnitude $M_w$")
    ax.set_ylabel("number of events")
    ax.set_ylim(bottom=0.7)
    ax.legend(loc="upper right", framealpha=0.9, fontsize=7)
    ax.set_title("Magnitudes of %d AE events (whole catalogue)" % h["cumulative"][0])
    _save(fig, path)
    return "Magnitude histogram and cumulative counts of the whole catalogue with fjdem's two Gutenberg-Richter " \
        "fits (/ae_b_values): maximum likelihood (Aki-Utsu, Mc by maximum curvature, +- Shi-Bolt standard error) " \
        "and least squares on log10 N(>= M) over the bins >= Mc (no error estimate)."


def _draw_b(ax, b, stages):
    """The sliding b of /ae_b_windows with its error, and each stage's b as a bar over the stage."""
    w = b.windows
    if w is not None:
        x = 100 * w["axial_strain_to"]
        ax.fill_between(x, w["b"] - w["b_error"], w["b"] + w["b_error"], color="#d62728", alpha=0.25, lw=0,
                        label="$\\pm$ Shi-Bolt standard error")
        ax.plot(x, w["b"], color="#d62728", lw=1.4, label=b.sliding_window_name())
    labelled = False
    for s in stages:
        e = b.stage(s["number"])
        if e is None or not math.isfinite(e["b"]):
            continue
        ax.errorbar(50 * (s["strain_from"] + s["strain_to"]), e["b"], yerr=e["b_error"],
                    xerr=50 * (s["strain_to"] - s["strain_from"]), fmt="none", ecolor="#1f4e79", lw=1.1,
                    capsize=2, label=None if labelled else "per stage, $\\pm$ Shi-Bolt")
        labelled = True
    ax.set_ylabel("b-value [-]")


def b_value_trend(run, path):
    b = _b_values(run)
    if b.windows is None:
        raise Skip("fewer events >= Mc than one sliding window (acoustic_emission.window_events = %d)"
                   % b.window_events)
    stages = run.stages()
    fig, ax = _figure(stages, twin=True)
    right = ax.twinx()
    shade_stages(right, stages)
    _draw_b(ax, b, stages)
    ax.set_xlabel("axial strain [%] (windows: at their last event)")
    ts = run.loading_series()
    right.plot(100 * ts["axial_strain"], ts["deviator_stress"] / 1e6, color="#555555", lw=1, label="deviator stress")
    right.set_ylabel("deviator stress [MPa]")
    right.set_ylim(bottom=0)
    ax.set_xlim(100 * ts["axial_strain"].min(), 100 * ts["axial_strain"].max())
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = right.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, loc="upper left", framealpha=0.9)  # b starts late, the stress low
    ax.set_zorder(right.get_zorder() + 1)
    ax.patch.set_visible(False)
    ax.set_title("b-value through the test: maximum likelihood, Mc of the whole catalogue", pad=14)
    stage_legend(fig, stages)
    _save(fig, path)
    return "Maximum-likelihood b-value (Aki-Utsu, Mc of the whole catalogue, +- Shi-Bolt standard error) over " \
        "%s against the axial strain of each window's last event, and per damage stage (/ae_b_windows, " \
        "/ae_b_values)." % b.sliding_window_name()


def r_values(run, path):
    ae, _ = _ae(run, 1)
    r = ae["r_value"][np.isfinite(ae["r_value"])]
    if len(r) == 0:
        raise Skip("no AE event with an R-value")
    tensile = run.parameter("acoustic_emission.tensile_threshold", 30.0)
    compressive = run.parameter("acoustic_emission.compressive_threshold", -30.0)
    fig, (left, bars) = plt.subplots(1, 2, figsize=(8.0, 3.8), gridspec_kw={"width_ratios": [1.3, 1]})
    fig.subplots_adjust(left=0.08, right=0.97, top=0.9, bottom=0.14, wspace=0.42)
    left.hist(r, bins=np.arange(-100, 101, 5), color="#aec7e8", edgecolor="white", lw=0.5)
    left.set_xlabel("R-value (Feignier-Young)")
    left.set_ylabel("number of events")
    for t in (tensile, compressive):
        left.axvline(t, color="#555555", ls=":", lw=1)
    cumulative = left.twinx()
    rs = np.sort(r)
    cumulative.plot(rs, np.arange(1, len(rs) + 1) / len(rs), color="black", lw=1.2)
    cumulative.set_ylabel("cumulative probability")
    cumulative.set_ylim(0, 1.02)
    left.set_xlim(-100, 100)
    left.set_title("R-values of %d events (thresholds %g, %g)" % (len(r), compressive, tensile))

    stage = ae["damage_stage"].astype(int)
    kinds = ae["source_type"].astype(int)
    numbers = sorted(set(stage.tolist()))
    bottom = np.zeros(len(numbers))
    for kind, (name, colour) in SOURCE_TYPES.items():
        counts = np.array([np.sum((stage == s) & (kinds == kind)) for s in numbers])
        bars.bar(range(len(numbers)), counts, bottom=bottom, color=colour, label=name, width=0.7)
        bottom += counts
    bars.set_xticks(range(len(numbers)))
    bars.set_xticklabels(["pre" if s == 0 else str(s) for s in numbers])
    bars.set_xlabel("damage stage")
    bars.set_ylabel("number of events")
    bars.legend(loc="upper left", framealpha=0.9)
    bars.set_title("Source types per stage")
    _save(fig, path)
    return "Distribution of R-values with the source-type thresholds, and source types per damage stage " \
        "(stage 'pre': before loading)."


def _rose_frames(run, rose, count):
    """Up to `count` frame steps of /fabric_rose at the start of loading, crack damage, peak and end."""
    steps = np.unique(rose["step"])
    stages = run.stages()
    if len(stages) == 6:
        targets = [(stages[0]["step_from"], "start of loading"), (stages[3]["step_to"], "crack damage"),
                   (stages[4]["step_to"], "peak"), (stages[5]["step_to"], "end")]
    else:
        targets = [(steps[0], "first frame"), (steps[len(steps) // 2], "middle"), (steps[-1], "last frame")]
    chosen = []
    for target, name in targets[:count]:
        step = steps[np.argmin(np.abs(steps - target))]
        if all(step != c[0] for c in chosen):
            chosen.append((step, name))
    return chosen


def _strain_at(run, step):
    ts = run.loading_series()
    if ts is None or len(ts["step"]) == 0:
        return float("nan")
    return float(np.interp(step, ts["step"], ts["axial_strain"]))


def _rose_bins(rose, rows, three_d):
    """Bin edges (angle, rad) and per bin: contact count and mean normal force of all contacts."""
    lo = rose["theta_lo" if three_d else "angle_lo"][rows]
    hi = rose["theta_hi" if three_d else "angle_hi"][rows]
    count_all, fn_all = rose["all_count"][rows], np.nan_to_num(rose["all_mean_fn"][rows])
    edges = np.unique(np.concatenate([lo, hi]))
    count = np.array([count_all[lo == a].sum() for a in edges[:-1]])  # 3D: summed around the axis
    force = np.array([(count_all * fn_all)[lo == a].sum() for a in edges[:-1]])
    mean_fn = np.divide(force, count, out=np.zeros_like(force), where=count > 0)
    return edges, count, mean_fn


def roses(run, path):
    rose = run.table("fabric_rose")
    if rose is None:
        raise Skip("no /fabric_rose (fabric off: fabric.enabled)")
    frames = _rose_frames(run, rose, 4)
    three_d = run.dimension == 3
    fig, axes = plt.subplots(2, len(frames), subplot_kw={"projection": "polar"},
                             figsize=(2.1 * len(frames) + 1.0, 5.0), squeeze=False)
    fig.subplots_adjust(left=0.12, right=0.95, top=0.8, bottom=0.04, hspace=0.35, wspace=0.3)
    data = [_rose_bins(rose, rose["step"] == step, three_d) for step, _ in frames]
    quantities = (("contact normals\n[1/rad]", [c / max(c.sum(), 1) / np.diff(e) for e, c, _ in data]),
                  ("mean normal\nforce [kN]", [f / 1e3 for _, _, f in data]))
    for row, (label, values) in enumerate(quantities):
        top = max(float(v.max()) for v in values)
        for j, (step, name) in enumerate(frames):
            ax, edges = axes[row][j], data[j][0]
            width = np.diff(edges)
            if three_d:
                # theta from the loading axis (up), drawn in the four quadrants of a meridian plane.
                ax.set_theta_zero_location("N")
                for centre in (0.0, np.pi):
                    for sign in (1, -1):
                        ax.bar(centre + sign * (edges[:-1] + 0.5 * width), values[j], width=width,
                               color="#4c72b0", edgecolor="white", lw=0.3)
            else:
                for shift in (0.0, np.pi):  # a direction and its opposite
                    ax.bar(edges[:-1] + shift, values[j], width=width, align="edge", color="#4c72b0",
                           edgecolor="white", lw=0.3)
            ax.set_xticks(np.radians([0, 90, 180, 270]))
            ax.set_xticklabels(["load", "", "", ""] if three_d else ["x", "load", "", ""], fontsize=7)
            if values[j].max() <= 0:
                ax.text(0.5, 0.5, "none yet", transform=ax.transAxes, ha="center", va="center", fontsize=7)
            if top > 0:
                ax.set_ylim(0, top)  # one scale per row, so the frames compare
                ax.set_yticks([0.5 * top, top])
                ax.set_yticklabels(["%.2g" % (0.5 * top), "%.2g" % top], fontsize=6)
                ax.set_rlabel_position(292.5)
            else:
                ax.set_yticks([])
            if row == 0:
                ax.set_title("%s\n$\\varepsilon_a$ = %.2f %%" % (name, 100 * _strain_at(run, step)), fontsize=8,
                             pad=12)
        box = axes[row][0].get_position()
        fig.text(0.01, 0.5 * (box.y0 + box.y1), label, ha="left", va="center", fontsize=8)
    fig.suptitle("Rose diagrams of all contacts (%s)" % ("angle from the loading axis, summed around it" if three_d
                                                         else "angle from x, loading along y"), fontsize=9, y=0.985)
    _save(fig, path)
    return "Rose diagrams of the contact normals (density) and of the mean normal force by direction at " \
        "chosen stages."


def fabric(run, path):
    t = run.loading_rows("fabric")
    if t is None:
        raise Skip("no /fabric (fabric off: fabric.enabled)")
    if len(t["step"]) < 2:
        raise Skip("fewer than two /fabric rows during loading")
    stages = run.stages()
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(6.4, 5.6), sharex=True)
    fig.subplots_adjust(left=0.12, right=0.96, top=0.92, bottom=0.2 if stages else 0.1, hspace=0.12)
    x = 100 * t["axial_strain"]
    colours = {"all": "black", "bonded": "#1f77b4", "unbonded": "#ff7f0e"}
    second = "b" if run.dimension == 3 else None
    for cls, colour in colours.items():
        top.plot(x, t[cls + "_a"], color=colour, lw=1.3, label="a, %s" % cls)
        bottom.plot(x, t[cls + "_a_force"], color=colour, lw=1.3, label="$a_f$, %s" % cls)
        if second:
            top.plot(x, t[cls + "_b"], color=colour, lw=1.0, ls="--", label="b, %s" % cls)
            bottom.plot(x, t[cls + "_b_force"], color=colour, lw=1.0, ls="--", label="$b_f$, %s" % cls)
    for ax in (top, bottom):
        shade_stages(ax, stages, label=ax is top)
        ax.axhline(0, color="#888888", lw=0.6)
        ax.legend(loc="best", ncol=2 if second else 1, framealpha=0.9, fontsize=7)
    top.set_ylabel("contact-normal anisotropy [-]")
    bottom.set_ylabel("normal-force anisotropy [-]")
    bottom.set_xlabel("axial strain [%]")
    bottom.set_xlim(x.min(), x.max())
    top.set_title("Fabric anisotropy through the test (docs/fabric.md)", pad=14)
    stage_legend(fig, stages)
    _save(fig, path)
    return "Contact-normal anisotropy a%s and contact-force anisotropy through the test, per class of contacts." % (
        " and b" if second else "")


def damage_map(run, path, frame):
    """Particles of the last frame coloured by damage; cracks and AE events beside them."""
    if frame is None:
        raise Skip("no particle frames in /frames")
    x, radius, damage = frame
    lateral, axial = 0, run.dimension - 1
    radius = radius.copy()
    if run.dimension == 3:
        # The slice through the specimen's middle plane normal to y: circles where spheres cut it.
        centre = 0.5 * (x[:, 1].min() + x[:, 1].max())
        dy = x[:, 1] - centre
        cut = np.abs(dy) < radius
        x, damage, radius = x[cut], damage[cut], np.sqrt(radius[cut] ** 2 - dy[cut] ** 2)
    cracks = run.table("cracks")
    ae = run.table("ae_events")
    fig, (left, right) = plt.subplots(1, 2, figsize=(7.2, 5.6), sharey=True)
    fig.subplots_adjust(left=0.09, right=0.98, top=0.9, bottom=0.2, wspace=0.08)
    mm = 1e3
    circles = EllipseCollection(2 * mm * radius, 2 * mm * radius, np.zeros(len(radius)), units="xy",
                                offsets=mm * x[:, [lateral, axial]], transOffset=left.transData, cmap="inferno_r",
                                edgecolors="none")
    circles.set_array(damage)
    circles.set_clim(0, max(0.5, float(damage.max())))
    left.add_collection(circles)
    bar = fig.colorbar(circles, cax=left.inset_axes([0.0, -0.17, 1.0, 0.035]), orientation="horizontal")
    bar.set_label("damage: broken share of installed bonded elements")
    left.set_title("particles, last frame" + (" (slice y = centre)" if run.dimension == 3 else ""))
    if cracks is not None:
        for kind, colour, name in ((1, TENSION, "tension"), (2, SHEAR, "shear")):
            sel = cracks["type"] == kind
            coords = (cracks["x"][sel], cracks["z"][sel] if run.dimension == 3 else cracks["y"][sel])
            right.plot(mm * coords[0], mm * coords[1], ".", ms=2, color=colour,
                       label="%s cracks (%d)" % (name, sel.sum()))
    if ae is not None:
        ok = np.isfinite(ae["mw"])
        if ok.any():
            mw = ae["mw"][ok]
            size = 4 + 40 * (mw - mw.min()) / max(mw.max() - mw.min(), 1e-9)
            coords = (ae["x"][ok], ae["z"][ok] if run.dimension == 3 else ae["y"][ok])
            right.scatter(mm * coords[0], mm * coords[1], s=size, facecolors="none", edgecolors="#2ca02c", lw=0.6,
                          label="AE events (size: $M_w$)")
    right.set_title("micro-cracks" + (" (projected on x-z)" if run.dimension == 3 else ""))
    width = float(run.specimen.get("width", 0.0))
    height = float(run.specimen.get("height", 0.0))
    for ax in (left, right):
        if width > 0 and height > 0:
            ax.add_patch(Rectangle((0, 0), mm * width, mm * height, fill=False, lw=0.6, color="#888888"))
        ax.set_aspect("equal")
        ax.set_xlabel("x [mm]")
        ax.autoscale_view()
    lo = mm * (x[:, [lateral, axial]] - radius[:, None]).min(axis=0)
    hi = mm * (x[:, [lateral, axial]] + radius[:, None]).max(axis=0)
    left.set_xlim(lo[0], hi[0])
    right.set_xlim(lo[0], hi[0])
    left.set_ylim(lo[1], hi[1])
    left.set_ylabel(("z" if run.dimension == 3 else "y") + " [mm] (loading axis)")
    if right.get_legend_handles_labels()[0]:
        right.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=1, frameon=False, fontsize=7.5, markerscale=3)
    _save(fig, path)
    return "Damage of each particle at the last frame, and where the micro-cracks and AE events formed."


def _last_rows(path, group, fields):
    """The last frame of a frame-rows group (docs/output.md, /joint_frames) as arrays, or None."""
    import h5py
    try:
        f = h5py.File(path, "r")
    except OSError:
        f = h5py.File(path, "r", swmr=True)
    with f:
        if group not in f:
            return None
        g = f[group]
        count = g["count"][:]
        k = len(count) - 1
        while k >= 0 and count[k] < 0:
            k -= 1
        if k < 0 or count[k] == 0:
            return None
        rows = slice(int(g["offset"][k]), int(g["offset"][k] + count[k]))
        return {name: g[name][rows] for name in fields}


def dic(run, path):
    """Virtual DIC (coupling/dic.hpp): the spread S of the strain scalar through the test and the
    surface displacement at the last DIC frame."""
    table = run.table("dic")
    if table is None:
        raise Skip("no /dic (virtual DIC off: dic.enabled)")
    stages = run.stages()
    fig, (left, right) = plt.subplots(1, 2, figsize=(8.4, 4.4), gridspec_kw={"width_ratios": [1.4, 1]})
    fig.subplots_adjust(left=0.08, right=0.9, top=0.88, bottom=0.26 if stages else 0.12, wspace=0.3)
    shade_stages(left, stages)
    use = np.isfinite(table["axial_strain"])
    x = 100 * table["axial_strain"][use]
    scalar = run.parameter("dic.scalar", "")
    line, = left.plot(x, table["deviation"][use], color="black", lw=1.3, label="S of the %s strain" % scalar)
    left.set_xlabel("axial strain [%]")
    left.set_ylabel("S: standard deviation of the surface strain [-]")
    left.set_title("DIC strain spread through the test", pad=14)
    left.legend(handles=[line], loc="upper left", framealpha=0.9)
    frame = _last_rows(run.path, "dic_frames", ["x", "u_horizontal"])
    if frame is None:
        right.text(0.5, 0.5, "no DIC frame", ha="center", va="center", transform=right.transAxes)
        right.set_axis_off()
    else:
        points, u = frame["x"], frame["u_horizontal"]
        axial = points[:, run.dimension - 1]
        if run.dimension == 3:
            centre = points[:, :2].mean(axis=0)
            across = np.degrees(np.arctan2(points[:, 1] - centre[1], points[:, 0] - centre[0]))
            right.set_xlabel("angle around the axis [deg]")
        else:
            across = 1e3 * points[:, 0]
            right.set_xlabel("x [mm]")
        dots = right.scatter(across, 1e3 * axial, c=1e6 * u, s=18, cmap="coolwarm", edgecolors="none")
        bar = fig.colorbar(dots, ax=right)
        bar.set_label("horizontal displacement [$\\mu$m]")
        right.set_ylabel("axial position [mm]")
        right.set_title("surface displacement, last DIC frame", pad=14)
    stage_legend(fig, stages)
    _save(fig, path)
    return "Spread S of the virtual-DIC surface strain through the test, and the horizontal surface " \
        "displacement at the last DIC frame."


def _stress_panel(ax, process, ts):
    ax.plot(100 * ts["axial_strain"], ts["deviator_stress"] / 1e6, color="black", lw=1.3)
    ax.set_ylabel("deviator\n[MPa]")
    ax.set_ylim(bottom=0)


def _ae_rate_panel(ax, process, ts):
    eps, moment = process.loading_events()
    edges = np.linspace(0.0, ts["axial_strain"].max(), 41)
    counts, _ = np.histogram(eps, edges)
    ax.stairs(counts * RATE_STRAIN / np.diff(edges), 100 * edges, color="#2ca02c", lw=1.2,
              label="AE rate")
    ax.set_ylabel("AE events per\n0.1 % strain")
    right = ax.twinx()
    right.step(100 * eps, moment, where="post", color="#8c564b", lw=1.2, label="cumulative M0")
    right.set_ylabel("cumulative M0\n[%s]" % process.moment_unit())
    right.set_ylim(bottom=0)
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = right.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, loc="upper left", framealpha=0.9, fontsize=7)


def _b_panel(ax, process, ts):
    _draw_b(ax, process.b, process.stages)
    ax.legend(loc="upper right", framealpha=0.9, fontsize=7)


def _source_panel(ax, process, ts):
    labelled = False
    for s in process.stages:
        shares = process.source_shares(s["number"])
        if shares is None:
            continue
        span, bottom = [100 * s["strain_from"], 100 * s["strain_to"]], 0.0
        for share, (name, colour) in zip(shares, SOURCE_TYPES.values()):
            ax.fill_between(span, bottom, bottom + share, color=colour, alpha=0.8, lw=0,
                            label=None if labelled else name)
            bottom += share
        labelled = True
    ax.set_ylim(0, 100)
    ax.set_ylabel("sources per\nstage [%]")
    ax.legend(loc="lower left", framealpha=0.9, fontsize=7, ncol=3)


def _fabric_panel(ax, process, ts):
    x = 100 * process.fabric["axial_strain"]
    right = ax.twinx()
    for column, name in process.fabric_columns():
        target, colour = (right, "#ff7f0e") if "force" in column else (ax, "black")
        target.plot(x, process.fabric[column], color=colour, lw=1.2, ls="--" if name.startswith("b") else "-",
                    label="%s (all contacts)" % name)
    ax.set_ylabel("contact-normal\nanisotropy")
    right.set_ylabel("normal-force\nanisotropy", color="#ff7f0e")
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = right.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, loc="upper left", framealpha=0.9, fontsize=7)


def _spread_panel(ax, process, ts):
    ax.plot(100 * process.dic["axial_strain"], process.dic["deviation"], color="#9467bd", lw=1.3)
    ax.set_ylabel("DIC spread S\n[-]")


def whole_process_indices(process, path):
    """Stress and every internal and surface index of the run against axial strain, stages shaded."""
    run, stages = process.run, process.stages
    if not stages:
        raise Skip("no /damage_stages (the curve analysis found no stages)")
    if not process.has_indices():
        raise Skip("no internal or surface index: acoustic emission, fabric and DIC are all off")
    ts = _loading(run)
    panels = [_stress_panel]
    if process.ae is not None:
        panels.append(_ae_rate_panel)
        if not process.b.missing:
            panels.append(_b_panel)
        panels.append(_source_panel)
    if process.fabric is not None:
        panels.append(_fabric_panel)
    if process.dic is not None:
        panels.append(_spread_panel)
    fig, axes = plt.subplots(len(panels), 1, sharex=True, figsize=(6.8, 1.5 * len(panels) + 1.5), squeeze=False)
    fig.subplots_adjust(left=0.15, right=0.85, top=1 - 0.5 / fig.get_figheight(),
                        bottom=1.15 / fig.get_figheight(), hspace=0.12)
    for ax, panel in zip(axes[:, 0], panels):
        shade_stages(ax, stages, label=ax is axes[0, 0])
        panel(ax, process, ts)
    axes[-1, 0].set_xlabel("axial strain [%]")
    axes[-1, 0].set_xlim(100 * ts["axial_strain"].min(), 100 * ts["axial_strain"].max())
    axes[0, 0].set_title("The whole process: internal and surface indices through the damage stages", pad=14)
    stage_legend(fig, stages)
    _save(fig, path)
    return "From the top: deviator stress; " + ", ".join(_PANEL_WORDS[p] for p in panels[1:]) + \
        "; against axial strain, the six damage stages shaded (docs/damage-stages.md)."


_PANEL_WORDS = {
    _ae_rate_panel: "AE events per 0.1 % axial strain (40 bins) with the cumulative scalar moment M0",
    _b_panel: "maximum-likelihood b (Mc of the whole catalogue, +- Shi-Bolt) over sliding windows and per stage",
    _source_panel: "the shares of tensile, shear and compressive sources in each stage",
    _fabric_panel: "contact-normal anisotropy and normal-force anisotropy of all contacts (/fabric)",
    _spread_panel: "the virtual-DIC strain spread S (/dic)",
}
