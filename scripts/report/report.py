#!/usr/bin/python3
"""fjdem report: PNG figures and a Markdown/HTML summary of one run (docs/report.md).

    /usr/bin/python3 scripts/report/report.py RUN.h5 [--output RUN_report]

Needs Debian's python3-h5py and python3-matplotlib (scripts/setup.sh installs them). Figures whose
data the run lacks (no acoustic emission, no fabric, no virtual DIC) are skipped, each with a line
in the summary saying why. Exit status 0 when the summary was written, 2 on bad input.
"""
import argparse
import html
import os
import sys

import h5py
import numpy as np

sys.dont_write_bytecode = True  # no __pycache__ in the source tree
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import figures  # noqa: E402
import seismology  # noqa: E402
from run_data import Run, number  # noqa: E402
from whole_process import WholeProcess  # noqa: E402

FIGURES = [
    ("stress_strain.png", "Stress-strain", figures.stress_strain),
    ("volumetric_strain.png", "Volumetric strain", figures.volumetric_strain),
    ("damage_map.png", "Damage and cracks", None),  # needs the last frame, drawn below
    ("magnitudes.png", "AE magnitudes", figures.magnitudes),
    ("b_value.png", "b-value through the test", figures.b_value_trend),
    ("r_values.png", "R-values and source types", figures.r_values),
    ("roses.png", "Rose diagrams", figures.roses),
    ("fabric.png", "Fabric anisotropy", figures.fabric),
    ("dic.png", "Virtual DIC", figures.dic),
    ("whole_process.png", "Whole process", None),  # drawn from the WholeProcess the tables use
]


def last_frame(path):
    """Positions, radii and damage of the last complete particle frame, or None."""
    try:
        f = h5py.File(path, "r")
    except OSError:
        f = h5py.File(path, "r", swmr=True)
    with f:
        if "frames/x" not in f or "frames/damage" not in f:
            return None
        steps = f["frames/step"][:]
        k = len(steps) - 1
        while k >= 0 and (steps[k] < 0 or np.isnan(f["frames/x"][k]).any()):
            k -= 1
        if k < 0:
            return None
        return f["frames/x"][k], f["frames/radius"][k], f["frames/damage"][k]


def results_table(run, b_values):
    a = run.curve_analysis()
    if a is None:
        return []
    rows = [("confining stress", number(a["confining_stress"], 1e6), "MPa"),
            ("peak axial stress", number(a["peak_axial_stress"], 1e6), "MPa"),
            ("peak deviator stress", number(a["peak_deviator"], 1e6), "MPa"),
            ("axial strain at peak", number(a["strain_at_peak"], 1e-2), "%"),
            ("E (tangent, 40-60 % of peak)", number(a["modulus"], 1e6), "MPa"),
            ("E0 (compaction stage)", number(a["initial_modulus"], 1e6), "MPa"),
            ("Poisson ratio", number(a["poisson_ratio"], 1, 3), "-"),
            ("crack initiation stress", number(a["crack_initiation_stress"], 1e6), "MPa"),
            ("crack damage stress", number(a["crack_damage_stress"], 1e6), "MPa")]
    cracks = run.table("cracks")
    if cracks is not None:
        rows.append(("micro-cracks: tension / shear", "%d / %d" % ((cracks["type"] == 1).sum(),
                                                                  (cracks["type"] == 2).sum()), "-"))
    ae = run.table("ae_events")
    if ae is not None:
        rows.append(("AE events", "%d" % len(ae["mw"]), "-"))
        rows += [(seismology.label(e), seismology.describe(e), "-") for e in b_values.headline()]
    return rows


def stage_rows(run, b_values):
    ae = run.table("ae_events")
    rows = []
    for s in run.stages():
        row = ["%d" % s["number"], s["name"],
               "%.3f - %.3f" % (100 * s["strain_from"], 100 * s["strain_to"]),
               "%.2f - %.2f" % (s["stress_from"] / 1e6, s["stress_to"] / 1e6), "%d" % s["cracks"]]
        if ae is not None:
            row.append("%d" % (ae["damage_stage"] == s["number"]).sum())
        if not b_values.missing:
            row.append(seismology.b_text(b_values.stage(s["number"])))
        rows.append(row)
    return rows


def markdown_table(header, rows):
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return lines


def html_table(header, rows):
    out = ["<table>", "<tr>" + "".join("<th>%s</th>" % html.escape(h) for h in header) + "</tr>"]
    out += ["<tr>" + "".join("<td>%s</td>" % html.escape(c) for c in r) + "</tr>" for r in rows]
    return out + ["</table>"]


def add_table(md, page, heading, header, rows, text=None, level=2):
    """A heading, a paragraph when given, and a table, in both the Markdown and the HTML summary."""
    md += ["#" * level + " " + heading, ""] + ([text, ""] if text else []) + markdown_table(header, rows) + [""]
    page += ["<h%d>%s</h%d>" % (level, html.escape(heading), level)] + (
        ["<p>%s</p>" % html.escape(text)] if text else []) + html_table(header, rows)


def draw_figures(run, folder, process):
    """Every figure the run has data for: (file, title, caption) drawn, and "title: why" for the rest."""
    special = {"damage_map.png": lambda r, path: figures.damage_map(r, path, last_frame(r.path)),
               "whole_process.png": lambda r, path: figures.whole_process_indices(process, path)}
    drawn, skipped = [], []
    for name, title, draw in FIGURES:
        path = os.path.join(folder, name)
        try:
            drawn.append((name, title, special.get(name, draw)(run, path)))
        except (figures.Skip, KeyError, IndexError, ValueError) as reason:
            # A missing column (KeyError) means a layout this script does not know: say so, go on.
            why = reason if isinstance(reason, figures.Skip) else "unexpected data layout (%s: %s)" % (
                type(reason).__name__, reason)
            skipped.append("%s: %s" % (title, why))
            if os.path.exists(path):
                os.remove(path)  # no stale figure of an earlier report
    return drawn, skipped


def whole_process_tables(md, page, process):
    """The per-stage indices and their correlation with the surface index (docs/report.md)."""
    if not process.stages or not process.has_indices():
        return
    header, rows = process.table()
    add_table(md, page, "Whole process", header, rows,
              "Per damage stage the internal indices next to the surface one: AE events and their rate, the "
              "scalar moment summed from the start of loading to the stage's end, fjdem's b of the stage, the "
              "source types; the anisotropies of all contacts interpolated at the stage's end strain (/fabric); "
              "the DIC strain spread S at the stage's end and its growth over the stage (/dic_stages); each where the "
              "run has the data.")
    correlations = process.correlations()
    if correlations:
        add_table(md, page, "Internal against surface indices",
                  ["internal index", "DIC evaluations", "Pearson r with S", "Spearman rho with S"], correlations,
                  process.correlation_method(), level=3)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", help="output HDF5 file of an fjdem run")
    parser.add_argument("--output", help="folder for the figures and summary (default RUN_report)")
    args = parser.parse_args()
    if not os.path.isfile(args.run):
        print("fjdem report: error: no such file: %s" % args.run, file=sys.stderr)
        return 2
    try:
        run = Run(args.run)
    except (OSError, KeyError) as e:
        print("fjdem report: error: %s is not an fjdem run file: %s" % (args.run, e), file=sys.stderr)
        return 2
    folder = args.output or os.path.splitext(args.run)[0] + "_report"
    os.makedirs(folder, exist_ok=True)

    process = WholeProcess(run)
    b_values = seismology.BValues(run)
    drawn, skipped = draw_figures(run, folder, process)
    if process.stages and process.has_indices():
        skipped += process.missing
    if run.table("ae_events") is not None and b_values.missing:
        skipped.insert(0, "AE b-values in the results and damage-stage tables: %s" % b_values.missing)
    if run.curve_analysis() is None:
        skipped.insert(0, "Results and damage stages: the file has no /curve_analysis (the run %s before the end of "
                          "loading, or had no loading stage)" % ("was stopped" if not run.closed else "ended"))
    title = run.meta.get("title", "") or os.path.basename(args.run)
    meta = "%s, fjdem %s, %dD, %s (%s threads), %s" % (
        os.path.basename(args.run), run.meta.get("version", "?"), run.dimension, run.meta.get("backend", "?"),
        run.meta.get("threads", "?"), run.meta.get("time", "?"))
    stage_header = ["stage", "name", "axial strain [%]", "deviator [MPa]", "cracks"]
    if run.table("ae_events") is not None:
        stage_header.append("AE events")
    if not b_values.missing:
        stage_header.append(b_values.stage_header())
    results, stages = results_table(run, b_values), stage_rows(run, b_values)

    md = ["# fjdem report: %s" % title, "", meta, ""]
    page = ["<!DOCTYPE html>", "<html><head><meta charset=\"utf-8\"><title>%s</title>" % html.escape(title),
            "<style>body{font-family:sans-serif;max-width:60em;margin:auto}table{border-collapse:collapse}"
            "td,th{border:1px solid #ccc;padding:2px 8px}img{max-width:100%}</style></head><body>",
            "<h1>fjdem report: %s</h1>" % html.escape(title), "<p>%s</p>" % html.escape(meta)]
    if results:
        add_table(md, page, "Results", ["quantity", "value", "unit"], results)
    if stages:
        add_table(md, page, "Damage stages", stage_header, stages)
    whole_process_tables(md, page, process)
    md += ["## Figures", ""]
    page += ["<h2>Figures</h2>"]
    for name, fig_title, caption in drawn:
        md += ["### %s" % fig_title, "", "![%s](%s)" % (fig_title, name), "", caption, ""]
        page += ["<h3>%s</h3>" % html.escape(fig_title), "<img src=\"%s\" alt=\"%s\">" % (name, html.escape(fig_title)),
                 "<p>%s</p>" % html.escape(caption)]
    md += ["## Not shown", ""] + ["- %s" % s for s in skipped] + [""]
    page += ["<h2>Not shown</h2>", "<ul>"] + ["<li>%s</li>" % html.escape(s) for s in skipped] + ["</ul>",
                                                                                               "</body></html>"]
    for name, lines in (("summary.md", md), ("index.html", page)):
        temporary = os.path.join(folder, name + ".tmp")
        with open(temporary, "w") as out:
            out.write("\n".join(lines) + "\n")
        os.replace(temporary, os.path.join(folder, name))
    print(os.path.join(folder, "summary.md"))
    for name, _, _ in drawn:
        print(os.path.join(folder, name))
    return 0


if __name__ == "__main__":
    sys.exit(main())
