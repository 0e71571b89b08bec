#!/usr/bin/env bash
# Compares one fjdem run summary (peak axial stress, tension and shear cracks) with OpenMP runs
# of the same scene for several seeds (bench/gpu/reference_openmp.txt, made by
# bench/gpu/make_reference.sh). A DEM run to failure is chaotic: round-off differences (another
# backend, another summation order in the hardware) grow into a different realisation, as a
# different seed does. So the check is statistical: each quantity within 3 standard deviations
# of the seeds' mean (a realisation of the same distribution lands there in > 99 % of cases).
#   compare.sh SUMMARY.txt REFERENCE.txt      exit status 0: within the spread
set -euo pipefail
summary=$1 reference=$2
value() { grep -F "$1" "$summary" | head -1 | awk '{print $NF}'; }
peak=$(value "peak axial stress [MPa]")
tension=$(value "tension cracks")
shear=$(value "shear cracks")
if [ -z "$peak" ] || [ -z "$tension" ] || [ -z "$shear" ]; then
  echo "compare: $summary has no peak stress or crack counts"
  exit 1
fi
awk -v peak="$peak" -v tension="$tension" -v shear="$shear" '
  /^#/ || NF < 4 { next }
  { n++; for (k = 2; k <= 4; k++) { s[k] += $k; q[k] += $k * $k } }
  END {
    if (n < 2) { print "compare: fewer than 2 reference runs"; exit 1 }
    name[2] = "peak axial stress [MPa]"; name[3] = "tension cracks"; name[4] = "shear cracks"
    got[2] = peak; got[3] = tension; got[4] = shear
    bad = 0
    for (k = 2; k <= 4; k++) {
      mean = s[k] / n
      sd = sqrt((q[k] - n * mean * mean) / (n - 1) > 0 ? (q[k] - n * mean * mean) / (n - 1) : 0)
      # A count is an integer: allow at least one crack either way.
      tol = 3 * sd; if (k > 2 && tol < 1) tol = 1
      ok = (got[k] - mean <= tol && mean - got[k] <= tol)
      printf "  %-24s %10.4g   OpenMP %d seeds: %10.4g +- %-8.3g  |diff| %8.3g <= %8.3g ? %s\n",
             name[k], got[k], n, mean, sd, (got[k] > mean ? got[k] - mean : mean - got[k]), tol, ok ? "ok" : "NO"
      if (!ok) bad = 1
    }
    exit bad
  }' "$reference"
