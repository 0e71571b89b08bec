#!/usr/bin/env bash
# Peer comparison (bench/compare/README.md): the same bonded uniaxial compression of the same
# spheres in Yade (JCFpm) and fjdem (flat joints), on the same cores, 1 and 2 threads; prints a
# Markdown table of particle-steps per second.
#
#   bench/compare/run.sh                 # size 8000, threads 1 and 2, about 4 minutes
#   SIZES="8000 30000" THREADS="1 2" YADE_STEPS=200 FJDEM_STEPS=600 bench/compare/run.sh
#
# Environment: SIZES (target sphere counts), THREADS, YADE_STEPS (timed Yade steps), FJDEM_STEPS
# (timed fjdem steps), REPEAT (interleaved tries, the best of each is kept; default 2), FJDEM
# (default build/openmp/fjdem), YADE (default yade), WORK (scratch folder, default
# ${TMPDIR:-/tmp}/fjdem_compare; the fjdem packs are kept there and reused).
# Exits 0 with "yade not installed: skipped" when there is no yade.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
cd "$root"

YADE=${YADE:-yade}
if ! command -v "$YADE" > /dev/null 2>&1; then
  echo "yade not installed: skipped (apt-get install yade on Debian/Ubuntu; or set YADE)"
  exit 0
fi
SIZES=${SIZES:-8000}
THREADS=${THREADS:-1 2}
YADE_STEPS=${YADE_STEPS:-200}
FJDEM_STEPS=${FJDEM_STEPS:-600}
REPEAT=${REPEAT:-2}
FJDEM=${FJDEM:-build/openmp/fjdem}
WORK=${WORK:-${TMPDIR:-/tmp}/fjdem_compare}
SCENE=scenes/ucs_3d_redbed.toml
BASE_STEPS=100  # the short fjdem run whose time is subtracted (start-up, joint install, output)
if [[ ! -x $FJDEM ]]; then
  echo "error: $FJDEM not found; build it first (cmake --build build/openmp) or set FJDEM" >&2
  exit 1
fi
mkdir -p "$WORK"

now() { date +%s.%N; }
max() { awk -v a="$1" -v b="$2" 'BEGIN { print (b > a ? b : a) }'; }
field() { sed -n "s/.*[[:space:]]$1=\([^[:space:]]*\).*/\1/p" | tail -1; }
summary_value() { sed -n "s/^ *$1 *//p" | tail -1; }  # a row of fjdem's run summary

# Cylinder of diameter D, height 2D holding about N spheres of fjdem's red-bed radii (mean
# 0.81 mm, Rmax/Rmin 1.66, uniform) at porosity 0.38 of the scene.
diameter_for() {
  awk -v n="$1" 'BEGIN { rm = 0.81e-3; q = 1.66; rmin = 2 * rm / (1 + q); rmax = q * rmin;
    r3 = (rmax^4 - rmin^4) / (4 * (rmax - rmin)); pi = atan2(0, -1);
    v = n * 4 / 3 * pi * r3 / (1 - 0.38); printf "%.5g", (2 * v / pi)^(1 / 3) }'
}

# Settings common to every fjdem step of the comparison: no fabric, no acoustic emission (Yade
# records neither), first and last frame only, and the fjdem pack kept short (packing is not timed).
common=(--set fabric.enabled=false --set acoustic_emission.enabled=false --set output.frame_interval=0)
pack_settings=(--set specimen.expansion_steps=1500 --set specimen.max_relax_steps=3000
               --set specimen.relax_force_ratio=0.01)

# fjdem loading run of exactly K steps: with a tiny strain limit the test stops at its first
# sample, and output.sample_interval = K puts that sample at step K. Prints "seconds steps dt".
# The log is left in $WORK/fjdem_run.log.
fjdem_run() {  # threads pack K [more --set ...]
  local t0 t1 log="$WORK/fjdem_run.log" threads=$1 pack=$2 k=$3
  shift 3
  t0=$(now)
  OMP_NUM_THREADS=$threads "$FJDEM" run "$SCENE" -q "${common[@]}" "$@" \
    --set specimen.load_from="\"$pack\"" --set output.sample_interval="$k" \
    --set loading.max_axial_strain=1e-9 -o "$WORK/fjdem_run.h5" > "$log" 2>&1 ||
    { cat "$log" >&2; return 1; }
  t1=$(now)
  echo "$(awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.4f", b - a }')" \
    "$(summary_value 'steps (after packing)' < "$log")" "$(summary_value 'time step \[s\]' < "$log")"
}

# particle-steps/s of the fjdem loading stage: (N x (K_B - K_A)) / (T_B - T_A) over a run of
# K_A = BASE_STEPS and one of K_B = BASE_STEPS + FJDEM_STEPS steps, so that start-up, reading the
# pack, installing the joints and writing the output cancel. Prints "rate dt".
fjdem_rate() {  # threads pack [more --set ...]
  local threads=$1 pack=$2 s_a k_a s_b k_b dt np
  shift 2
  read -r s_a k_a dt <<< "$(fjdem_run "$threads" "$pack" "$BASE_STEPS" "$@")"
  read -r s_b k_b dt <<< "$(fjdem_run "$threads" "$pack" "$((BASE_STEPS + FJDEM_STEPS))" "$@")"
  np=$(summary_value particles < "$WORK/fjdem_run.log")
  echo "$(awk -v n="$np" -v ka="$k_a" -v kb="$k_b" -v a="$s_a" -v b="$s_b" \
    'BEGIN { printf "%.4g", n * (kb - ka) / (b - a) }')" "$dt"
}

load0=$(cut -d' ' -f1-3 /proc/loadavg)
rows=()
for n in $SIZES; do
  d=$(diameter_for "$n")
  h=$(awk -v d="$d" 'BEGIN { printf "%.5g", 2 * d }')
  pack="$WORK/pack_${n}.h5"
  if [[ ! -f $pack ]]; then
    echo "fjdem pack: about $n spheres, cylinder D = $d m, H = $h m (not timed)" >&2
    OMP_NUM_THREADS=2 "$FJDEM" pack "$SCENE" -q "${common[@]}" "${pack_settings[@]}" \
      --set specimen.width="$d" --set specimen.height="$h" -o "$pack" > "$WORK/pack_${n}.log" 2>&1 ||
      { cat "$WORK/pack_${n}.log" >&2; exit 1; }
  fi
  for t in $THREADS; do
    f1_rate=0 f8_rate=0 y_rate=0
    for ((rep = 1; rep <= REPEAT; ++rep)); do  # interleaved, the best of REPEAT of each
      echo "N ~ $n, $t thread(s), try $rep/$REPEAT: fjdem, flat joints of 1 x 1 element," \
        "$BASE_STEPS and $((BASE_STEPS + FJDEM_STEPS)) steps" >&2
      read -r rate dt <<< "$(fjdem_rate "$t" "$pack" --set flat_joint.rings=1 --set flat_joint.sectors=1)"
      f1_rate=$(max "$f1_rate" "$rate")
      echo "N ~ $n, $t thread(s), try $rep/$REPEAT: fjdem, flat joints of 2 x 4 elements (the scene's)" >&2
      read -r rate dt <<< "$(fjdem_rate "$t" "$pack")"
      f8_rate=$(max "$f8_rate" "$rate")
      echo "N ~ $n, $t thread(s), try $rep/$REPEAT: yade -j$t, $YADE_STEPS steps, dt $dt s" >&2
      ylog="$WORK/yade_${n}_j${t}.log"
      OMP_NUM_THREADS=$t "$YADE" -j"$t" -n -x "$here/yade_ucs.py" --h5 "$pack" --steps "$YADE_STEPS" \
        --dt "$dt" > "$ylog" 2>&1 || { tail -20 "$ylog" >&2; exit 1; }
      result=$(grep '^RESULT yade' "$ylog")
      y_rate=$(max "$y_rate" "$(field particle_steps_per_s <<< "$result")")
    done
    np=$(summary_value particles < "$WORK/fjdem_run.log")
    joints=$(summary_value 'flat joints installed' < "$WORK/fjdem_run.log")
    bonded=$(summary_value 'of which bonded' < "$WORK/fjdem_run.log")
    f_ipp=$(awk -v n="$np" -v j="$joints" -v b="$bonded" 'BEGIN { printf "%.2f (%.2f bonded)", 2 * j / n, 2 * b / n }')
    y_ipp=$(field interactions_per_particle <<< "$result")
    y_bpp=$(field bonds_per_particle <<< "$result")
    y_threads=$(field threads <<< "$result")
    rows+=("$(awk -v np="$np" -v t="$t" -v yt="$y_threads" -v y="$y_rate" -v f8="$f8_rate" -v f1="$f1_rate" \
      -v yi="$y_ipp" -v yb="$y_bpp" -v fi="$f_ipp" \
      'BEGIN { printf "| %d | %d (yade %d) | %.3g | %.3g | %.2f | %.3g | %.2f | %.2f (%.2f bonded) | %s |",
               np, t, yt, y, f8, f8 / y, f1, f1 / y, yi, yb, fi }')")
  done
done

echo
echo "Machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | sed 's/.*: //'); $(date -u +%Y-%m-%d);" \
  "fjdem $("$FJDEM" --version 2>/dev/null | head -1 | sed 's/^fjdem *//'), $("$YADE" --version 2>/dev/null | head -1 | sed 's/Yade version: /Yade /')"
echo "fjdem: $FJDEM, OMP_NUM_THREADS = threads; Yade -j threads; timed steps: Yade $YADE_STEPS, fjdem $FJDEM_STEPS" \
  "(loading stage, dt $dt s in both); best of $REPEAT interleaved tries; load average before: $load0, after: $(cut -d' ' -f1-3 /proc/loadavg)"
echo
echo "| N | threads | Yade JCFpm particle-steps/s | fjdem 2x4 particle-steps/s | fjdem 2x4 / Yade | fjdem 1x1 particle-steps/s | fjdem 1x1 / Yade | Yade interactions per particle | fjdem joints per particle |"
echo "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"
printf '%s\n' "${rows[@]}"
