"""The whole damage process of a run (docs/report.md, Whole process): per damage stage the internal
indices (AE rate, cumulative moment, b, source types, fabric and force anisotropy) next to the
surface one (the DIC strain spread S), and how internal and surface indices correlate over the test.

Every b is fjdem's own (seismology.BValues). Indices whose data the run lacks are left out, each
with a line in `missing` saying why.
"""
import numpy as np

import seismology
from run_data import number

RATE_STRAIN = 1e-3  # the AE rate is counted per 0.1 % of axial strain
SOURCE_TYPES = (1, 2, 3)  # tensile, shear, compressive (/ae_events source_type)


def ranks(x):
    """Ranks from 0, ties given their mean rank (for Spearman's coefficient)."""
    order = np.argsort(x, kind="mergesort")
    rank = np.empty(len(x))
    rank[order] = np.arange(len(x))
    _, tie, count = np.unique(x, return_inverse=True, return_counts=True)
    return (np.bincount(tie, rank) / count)[tie]


def pearson(x, y):
    if len(x) < 3 or np.std(x) == 0 or np.std(y) == 0:
        return float("nan")
    return float(np.corrcoef(x, y)[0, 1])


def spearman(x, y):
    return pearson(ranks(x), ranks(y))


class WholeProcess:
    """The indices of one run through its six damage stages."""

    def __init__(self, run):
        self.run = run
        self.stages = run.stages()
        self.missing = []
        self.ae = self._ae_events()
        self.b = seismology.BValues(run) if self.ae is not None else None
        if self.b is not None and self.b.missing:
            self.missing.append("Whole process, b per stage and sliding b: %s" % self.b.missing)
        self.fabric = self._fabric()
        self.dic, self.dic_stages = self._dic()

    def _ae_events(self):
        ae = self.run.table("ae_events")
        if ae is None:
            self.missing.append("Whole process, AE indices (rate, moment, b, source types): no /ae_events "
                                "(acoustic emission off: acoustic_emission.enabled, or no event)")
        return ae

    def _fabric(self):
        table = self.run.loading_rows("fabric")
        if table is None:
            self.missing.append("Whole process, fabric and force anisotropy: no /fabric (fabric off: fabric.enabled)")
        return table

    def _dic(self):
        dic, stages = self.run.table("dic"), self.run.table("dic_stages")
        if dic is None or stages is None:
            self.missing.append("Whole process, surface index S and its correlation with the internal indices: no "
                                "/dic and /dic_stages (virtual DIC off: dic.enabled)")
            return None, None
        use = np.isfinite(dic["axial_strain"]) & np.isfinite(dic["deviation"])
        return {k: v[use] for k, v in dic.items()}, stages

    def has_indices(self):
        return any(x is not None for x in (self.ae, self.fabric, self.dic))

    # Internal indices at given axial strains -------------------------------------------------

    def fabric_at(self, strain, column):
        """A /fabric column (class "all") interpolated linearly in axial strain."""
        return np.interp(strain, self.fabric["axial_strain"], self.fabric[column])

    def fabric_columns(self):
        """(column, name) of the anisotropies shown: a and the normal-force anisotropy (3D: b too)."""
        columns = [("all_a", "a"), ("all_a_force", "a_f")]
        if self.run.dimension == 3:
            columns += [("all_b", "b"), ("all_b_force", "b_f")]
        return columns

    def loading_events(self):
        """The loading stage's events in order of the axial strain of their first crack: that strain and
        the M0 summed up to each event."""
        use = np.isfinite(self.ae["axial_strain"])
        order = np.argsort(self.ae["axial_strain"][use], kind="stable")
        return self.ae["axial_strain"][use][order], np.cumsum(self.ae["m0"][use][order])

    def cumulative_ae_at(self, strain):
        """Events and summed M0 whose first crack came at or before each strain."""
        eps, moment = self.loading_events()
        count = np.searchsorted(eps, strain, side="right")
        return count, np.concatenate([[0.0], moment])[count]

    # Per stage -------------------------------------------------------------------------------

    def source_shares(self, stage):
        """Tensile, shear and compressive shares (%) of the events of one stage; None without events."""
        in_stage = self.ae["damage_stage"] == stage
        if not in_stage.any():
            return None
        return [100.0 * np.sum(in_stage & (self.ae["source_type"] == t)) / in_stage.sum() for t in SOURCE_TYPES]

    def moment_unit(self):
        return "N m" if self.run.dimension == 3 else "N m per m"

    def table(self):
        """The per-stage table: header and rows of text."""
        header = ["stage"]
        if self.ae is not None:
            header += ["AE events", "AE rate [events per 0.1 % axial strain]",
                       "cumulative M0 at the end [%s]" % self.moment_unit()]
            if self.b is not None and not self.b.missing:
                header.append(self.b.stage_header())
            header.append("tensile / shear / compressive [%]")
        if self.fabric is not None:
            header += ["fabric %s (all contacts) at the end" % name for _, name in self.fabric_columns()]
        if self.dic_stages is not None:
            header += ["S at the end", "S growth over the stage"]
        return header, [self._stage_row(s) for s in self.stages]

    def _stage_row(self, s):
        stage = s["number"]
        row = ["%d %s" % (stage, s["name"])]
        if self.ae is not None:
            events = int(np.sum(self.ae["damage_stage"] == stage))
            width = s["strain_to"] - s["strain_from"]
            staged = (self.ae["damage_stage"] >= 1) & (self.ae["damage_stage"] <= stage)
            shares = self.source_shares(stage)
            row += ["%d" % events, "%.3g" % (events * RATE_STRAIN / width) if width > 0 else "-",
                    "%.3g" % self.ae["m0"][staged].sum()]
            if self.b is not None and not self.b.missing:
                row.append(seismology.b_text(self.b.stage(stage)))
            row.append("%.0f / %.0f / %.0f" % tuple(shares) if shares else "-")
        if self.fabric is not None:
            row += [number(float(self.fabric_at(s["strain_to"], c)), 1, 3) for c, _ in self.fabric_columns()]
        if self.dic_stages is not None:
            k = int(np.argmax(self.dic_stages["stage"] == stage))
            s_to, s_from = self.dic_stages["deviation_to"][k], self.dic_stages["deviation_from"][k]
            row += [number(s_to, 1, 3), number(s_to - s_from, 1, 3)]
        return row

    # Internal against surface ----------------------------------------------------------------

    def correlations(self):
        """Rows (internal index, evaluations, Pearson r, Spearman rho) of S against each internal index
        over the DIC evaluations of the loading stage; [] without DIC or internal indices."""
        if self.dic is None:
            return []
        strain, spread = self.dic["axial_strain"], self.dic["deviation"]
        series = []
        if self.ae is not None:
            count, moment = self.cumulative_ae_at(strain)
            series += [("cumulative AE events", count), ("cumulative M0", moment)]
        if self.fabric is not None:
            series += [("fabric %s (all contacts)" % name, self.fabric_at(strain, c)) for c, name in
                       self.fabric_columns()]
        rows = []
        for name, values in series:
            use = np.isfinite(values)
            rows.append([name, "%d" % use.sum(), number(pearson(values[use], spread[use]), 1, 3),
                         number(spearman(values[use], spread[use]), 1, 3)])
        return rows

    def correlation_method(self):
        return ("Pearson r (linear) and Spearman rho (of ranks, ties at their mean rank) of the DIC strain spread S "
                "against each internal index over the DIC evaluations of the loading stage (/dic rows); the AE "
                "counts and moments sum the events whose first crack came at or before the evaluation's axial "
                "strain, the fabric is interpolated linearly in axial strain between /fabric rows. Both sides grow "
                "with the strain, so a high rank correlation says that they grow together, not that one drives the "
                "other.")
