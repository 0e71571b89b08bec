"""The Gutenberg-Richter statistics of a run as fjdem computed them (analysis/bvalue.cpp), and the words
they are shown with.

fjdem writes them into the run file at the end of the run: /ae_magnitudes (the histogram),
/ae_b_values (one row per estimate: estimator, window, Mc, b, its Shi-Bolt error) and /ae_b_windows
(the sliding windows); docs/output.md. The report reads them and estimates nothing itself, so that
its b-values are those of the run summary and of `fjdem ae`, worded as they word them
(analysis/bvalue.cpp, b_window_name and describe_b).
"""
import math

from run_data import STAGE_NAMES

# analysis/bvalue.hpp: BEstimator, the window codes, kMinEventsForB.
MAX_LIKELIHOOD, LEAST_SQUARES = 1, 2
WHOLE_CATALOGUE, BEFORE_PEAK = -1, 0  # 1..6: a damage stage, with the whole catalogue's Mc
ESTIMATOR_NAMES = {MAX_LIKELIHOOD: "maximum likelihood", LEAST_SQUARES: "least squares"}
MIN_EVENTS = 10


def window_name(window):
    if window == WHOLE_CATALOGUE:
        return "whole catalogue"
    if window == BEFORE_PEAK:
        return "before the peak (stages 1-5, own Mc)"
    named = 1 <= window <= len(STAGE_NAMES)
    return "stage %d" % window + (" " + STAGE_NAMES[window - 1] if named else "")


def b_text(estimate):
    """A maximum-likelihood b in a table whose header names its estimator, Mc and error."""
    if estimate is None or not math.isfinite(estimate["b"]):
        return "-"
    return "%.3f +- %.3f" % (estimate["b"], estimate["b_error"])


def describe(estimate):
    """The value with its uncertainty and Mc, as the run summary and `fjdem ae` print it."""
    mc, b, events = estimate["mc"], estimate["b"], int(estimate["events"])
    if not math.isfinite(mc):
        return "- (no event with a magnitude)"
    if estimate["estimator"] == LEAST_SQUARES:
        if math.isfinite(b):
            return "%.3f (no error estimate; fit over the bins >= Mc %.2f)" % (b, mc)
        return "- (fewer than 3 bins >= Mc %.2f)" % mc
    if math.isfinite(b):
        return "%.3f +- %.3f (Shi-Bolt standard error; Mc %.2f by maximum curvature, %d events >= Mc)" % (
            b, estimate["b_error"], mc, events)
    return "- (%d events >= Mc %.2f, fewer than %d)" % (events, mc, MIN_EVENTS)


def window_and_estimator(estimate):
    return "%s, %s" % (window_name(estimate["window"]), ESTIMATOR_NAMES[estimate["estimator"]])


def label(estimate):
    """As `fjdem ae` and the run summary label it (analysis/bvalue.cpp, b_line)."""
    return "b, " + window_and_estimator(estimate)


class BValues:
    """The AE statistics tables of one run. `missing` says why there are none (None when there are)."""

    def __init__(self, run):
        self.rows = run.table("ae_b_values")
        self.windows = run.table("ae_b_windows")
        self.magnitudes = run.table("ae_magnitudes")
        self.window_events = int(run.parameter("acoustic_emission.window_events", 0))
        self.bin = float(run.parameter("acoustic_emission.magnitude_bin", 0.1))
        self.missing = None
        if "ae_events" not in run.tables:
            self.missing = "no /ae_events (acoustic emission off: acoustic_emission.enabled)"
        elif self.rows is None:
            self.missing = ("the file has no /ae_b_values: fjdem writes the AE statistics when a run ends, and this "
                            "run did not end (killed, or written by an older fjdem); the report does not recompute "
                            "them (`fjdem ae RUN.h5` does, from the catalogue)")

    def estimate(self, estimator, window):
        """One row of /ae_b_values as a dict, or None."""
        if self.rows is None:
            return None
        for k in range(len(self.rows["estimator"])):
            if int(self.rows["estimator"][k]) == estimator and int(self.rows["window"][k]) == window:
                return {c: float(v[k]) for c, v in self.rows.items()}
        return None

    def headline(self):
        """The whole catalogue's two estimates and the one before the peak, in the summary's order."""
        found = [self.estimate(MAX_LIKELIHOOD, WHOLE_CATALOGUE), self.estimate(LEAST_SQUARES, WHOLE_CATALOGUE),
                 self.estimate(MAX_LIKELIHOOD, BEFORE_PEAK)]
        return [e for e in found if e is not None]

    def stage(self, number):
        return self.estimate(MAX_LIKELIHOOD, number)

    def stage_header(self):
        """The per-stage b column's header: estimator, Mc, uncertainty."""
        whole = self.estimate(MAX_LIKELIHOOD, WHOLE_CATALOGUE)
        mc = "%.2f " % whole["mc"] if whole is not None and math.isfinite(whole["mc"]) else ""
        return "b (maximum likelihood, Mc %sof the whole catalogue, +- Shi-Bolt)" % mc

    def sliding_window_name(self):
        """As `fjdem ae` names its windows (analysis/bvalue.cpp, analyse_catalogue: moved by a tenth)."""
        return "sliding windows of %d events >= Mc (shift %d)" % (self.window_events, max(1, self.window_events // 10))
