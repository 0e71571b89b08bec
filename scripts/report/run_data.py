"""Reading one fjdem run file (layout: docs/output.md) into numpy arrays for the report."""
import math

import h5py
import numpy as np

# analysis/curve.cpp, damage_stage_names(): the six stages in order (docs/damage-stages.md).
STAGE_NAMES = ["compaction", "elastic (early)", "elastic (middle)", "elastic (late)",
               "accelerated cracking", "post-peak failure"]


def number(value, scale=1.0, digits=4):
    """A value of the file as text, "-" where it is missing or not finite."""
    return "-" if value is None or not math.isfinite(value) else ("%." + str(digits) + "g") % (value / scale)


def open_run(path):
    """A closed file opens read-only; one whose writer runs or was killed only as SWMR reader."""
    try:
        return h5py.File(path, "r"), True
    except OSError:
        return h5py.File(path, "r", swmr=True), False


def _text(value):
    return value.decode() if isinstance(value, bytes) else str(value)


class Run:
    """The tables, the scene and the frame times of one run."""

    def __init__(self, path):
        self.path = path
        f, self.closed = open_run(path)
        with f:
            self.meta = {k: (_text(v) if isinstance(v, (bytes, str)) else v.item() if hasattr(v, "item") else v)
                         for k, v in f["meta"].attrs.items()}
            self.dimension = int(self.meta.get("dimension", 2))
            self.parameters = {}
            if "scene/resolved/keys" in f:
                keys = [_text(k) for k in f["scene/resolved/keys"][:]]
                values = [_text(v) for v in f["scene/resolved/values"][:]]
                self.parameters = dict(zip(keys, values))
            self.tables = {}
            for name, group in f.items():
                if isinstance(group, h5py.Group) and "columns" in group.attrs:
                    self.tables[name] = self._read_table(group)
            self.specimen = dict(f["specimen"].attrs) if "specimen" in f else {}
            self.frame_steps = f["frames/step"][:] if "frames/step" in f else np.zeros(0)

    def _read_table(self, group):
        """The complete rows (docs/output.md, After a kill)."""
        columns = [_text(c) for c in group.attrs["columns"]]
        values = {c: group[c][:] for c in columns}
        rows = min((len(v) for v in values.values()), default=0)
        if not self.closed:
            while rows > 0 and any(np.isnan(values[c][rows - 1]) for c in columns):
                rows -= 1
        return {c: v[:rows] for c, v in values.items()}

    def table(self, name):
        """The table as a dict of columns, or None when the run has none (or it is empty)."""
        t = self.tables.get(name)
        if t is None or len(next(iter(t.values()), [])) == 0:
            return None
        return t

    def parameter(self, key, default=None):
        value = self.parameters.get(key)
        if value is None:
            return default
        try:
            return float(value)
        except ValueError:
            return value.strip('"')

    # The loading stage ------------------------------------------------------------------------

    def curve_analysis(self):
        """One row of /curve_analysis as a dict of floats, or None."""
        t = self.table("curve_analysis")
        return {k: float(v[0]) for k, v in t.items()} if t is not None else None

    def loading_rows(self, name):
        """The rows of a table with `step` and `axial_strain` that belong to the axial loading stage (all
        rows when there is no analysis), or None. A confined test's last confining sample shares the
        loading's first step; its strain is the confinement's, so it is left out."""
        t = self.table(name)
        if t is None:
            return None
        analysis = self.curve_analysis()
        keep = np.ones(len(t["step"]), dtype=bool)
        if analysis is not None:
            start = analysis["start_step"]
            keep = (t["step"] > start) | ((t["step"] == start) & (t["axial_strain"] == 0))
        return {k: v[keep] for k, v in t.items()}

    def loading_series(self):
        """The time-series rows of the axial loading stage."""
        return self.loading_rows("time_series")

    def stages(self):
        """The six damage stages as a list of dicts (number, name, bounds, cracks), or []."""
        t = self.table("damage_stages")
        if t is None:
            return []
        stages = []
        for r in range(len(t["stage"])):
            s = {k: float(v[r]) for k, v in t.items()}
            s["number"] = int(s["stage"])
            s["name"] = STAGE_NAMES[s["number"] - 1] if 1 <= s["number"] <= 6 else "stage %d" % s["number"]
            stages.append(s)
        return stages
