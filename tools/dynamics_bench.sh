# tools/dynamics_bench.sh — the model card's tables under robot dynamics (lics.sim.dynamics), and their report.
#
# Run from the repository root with the venv on PATH: `bash tools/dynamics_bench.sh` (hours on 2 cores; every
# bench resumes where it stopped). BARN test50 with each world's reference path (the paper's static plan):
#   gazebo   (the default robot)  lics (safety on), lics_paper, lics_release, fsmt; 1.2-2.0 m/s; TRIALS trials
#   stress   (gazebo's latencies and time constants doubled)  lics, lics_release; 1.2-2.0 m/s; STRESS_TRIALS
#   envelope (gazebo + latency 0.1 s, tau_v = tau_w = 0.25 s)  lics; 1.2-1.8 m/s; STRESS_TRIALS
#   ideal    (the robot that obeys at once)  lics; 1.2-2.0 m/s; IDEAL_TRIALS
#   robustness  latency 0 / 0.05 / 0.1 s × tau 0 / 0.1 / 0.2 s on gazebo; the four policies; 1.4 and 2.0 m/s;
#               GRID_TRIALS trial(s)
#   generated   GEN_COUNT generated BARN-method worlds (seed 5000; the network saw no generated world), gazebo; lics, lics_release, fsmt;
#               1.4 and 2.0 m/s; 1 trial
# then `lics report` per dynamics into build/bench/dyn/report_NAME (and, with MODEL_CARD set, the card's
# sections results_gazebo / results_ideal / results_stress / results_envelope), and tools/robustness.py.
#
# Environment: BARN_DIR (../shared/barn), OUT (build/bench/dyn), WORKERS (2), TRIALS (3), STRESS_TRIALS (stress
# and envelope; TRIALS), IDEAL_TRIALS (TRIALS), GRID_TRIALS (1),
# GEN_COUNT (200), RELEASE (../shared/peer/lics_release_transformer_99.pth), ONLY (space-separated parts of:
# gazebo stress envelope ideal robustness generated report; default all), WHO (`lics`, `peers` or both: whose
# benches run; default both; the peers' results do not change with the shipped chain), MODEL_CARD (unset: leave
# it alone).
set -euo pipefail
BARN_DIR=${BARN_DIR:-../shared/barn}
OUT=${OUT:-build/bench/dyn}
WORKERS=${WORKERS:-2}
TRIALS=${TRIALS:-3}
GRID_TRIALS=${GRID_TRIALS:-1}
STRESS_TRIALS=${STRESS_TRIALS:-$TRIALS}
IDEAL_TRIALS=${IDEAL_TRIALS:-$TRIALS}
GEN_COUNT=${GEN_COUNT:-200}
RELEASE=${RELEASE:-../shared/peer/lics_release_transformer_99.pth}
ONLY=${ONLY:-gazebo stress envelope robustness ideal generated report}
WHO=${WHO:-lics peers}
SPEEDS=1.2,1.4,1.6,1.8,2.0
REL="--policy-opt lics_release:model=$RELEASE"
B="lics bench --worlds $BARN_DIR --split test50 --planner reference --workers $WORKERS --no-progress"
ENVELOPE="--dynamics-opt latency=0.1 --dynamics-opt tau_v=0.25 --dynamics-opt tau_w=0.25"
mkdir -p "$OUT"
want() { case " $ONLY " in *" $1 "*) return 0 ;; *) return 1 ;; esac; }
# L and P run their command only for the shipped chain (lics) or only for its peers
L() { case " $WHO " in *" lics "*) "$@" ;; esac; }
P() { case " $WHO " in *" peers "*) "$@" ;; esac; }

if want gazebo; then
  L $B --policy lics --safety on --speeds $SPEEDS --trials $TRIALS --dynamics gazebo --out $OUT/gazebo_lics
  P $B --policy fsmt,lics_paper,lics_release $REL --safety off --speeds $SPEEDS --trials $TRIALS --dynamics gazebo \
     --out $OUT/gazebo_peers
fi
if want stress; then
  L $B --policy lics --safety on --speeds $SPEEDS --trials $STRESS_TRIALS --dynamics stress --out $OUT/stress_lics
  P $B --policy lics_release $REL --safety off --speeds $SPEEDS --trials $STRESS_TRIALS --dynamics stress --out $OUT/stress_release
fi
if want envelope; then
  L $B --policy lics --safety on --speeds 1.2,1.4,1.6,1.8 --trials $STRESS_TRIALS $ENVELOPE --out $OUT/envelope_lics
fi
if want ideal; then
  L $B --policy lics --safety on --speeds $SPEEDS --trials $IDEAL_TRIALS --dynamics ideal --out $OUT/ideal_lics
fi
if want robustness; then
  for L in 0 0.05 0.1; do
    for T in 0 0.1 0.2; do
      D="--dynamics gazebo --dynamics-opt latency=$L --dynamics-opt tau_v=$T --dynamics-opt tau_w=$T"
      L $B --policy lics --safety on --speeds 1.4,2.0 --trials $GRID_TRIALS $D --out $OUT/grid_L${L}_T${T}_lics
      P $B --policy lics_paper,lics_release,fsmt $REL --safety off --speeds 1.4,2.0 --trials $GRID_TRIALS $D \
         --out $OUT/grid_L${L}_T${T}_peers
    done
  done
fi
if want generated; then
  [ -d $OUT/generated_worlds ] || lics worlds generate --count $GEN_COUNT --seed 5000 --out $OUT/generated_worlds
  G="lics bench --worlds $OUT/generated_worlds --split all --planner reference --workers $WORKERS --no-progress --speeds 1.4,2.0"
  L $G --policy lics --safety on --trials 1 --dynamics gazebo --out $OUT/generated_lics
  P $G --policy lics_release,fsmt $REL --safety off --trials 1 --dynamics gazebo --out $OUT/generated_peers
fi
if want report; then
  # with MODEL_CARD set: each report fills its section of the card (and copies its report.json, tables.md and
  # plots to models/results/NAME); the gazebo one also fills README.md's results_gazebo
  R="lics report --no-grid --experts fsmt --tables table1,table3"
  card() {  # card SECTION ASSETS [README]
    [ -n "${MODEL_CARD:-}" ] || return 0
    echo --model-card "$MODEL_CARD" --section "$1" --assets "$2" ${3:+--readme "$3"}
  }
  $R --results $OUT/gazebo_lics $OUT/gazebo_peers --dynamics gazebo --out $OUT/report_gazebo \
     $(card results_gazebo models/results/gazebo README.md)
  $R --results $OUT/stress_lics $OUT/stress_release --dynamics stress --out $OUT/report_stress \
     $(card results_stress models/results/stress)
  $R --results $OUT/envelope_lics --out $OUT/report_envelope $(card results_envelope models/results/envelope)
  $R --results $OUT/ideal_lics --dynamics ideal --out $OUT/report_ideal $(card results_ideal models/results/ideal)
  lics report --no-grid --experts fsmt --tables table1 --results $OUT/generated_lics $OUT/generated_peers \
     --dynamics gazebo --out $OUT/report_generated $(card generated models/results/generated)
  python tools/robustness.py --results $OUT/grid_* --out $OUT/robustness
  if [ -n "${MODEL_CARD:-}" ]; then
    mkdir -p models/results/robustness && cp $OUT/robustness/robustness.* models/results/robustness/
    python tools/robots_table.py --report ideal=models/results/ideal/report.json \
      --report stress=models/results/stress/report.json \
      --report "latency 0.1 s, τ 0.25 s=models/results/envelope/report.json" --readme README.md --section robots \
      --note "Success % on test50 (reference path, 3 trials a world): \`lics\` through the safety check."
  fi
fi
