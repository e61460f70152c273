# tools/bench.sh — `make bench`: micro-benchmarks + closed-loop benchmarks + the report.
#
# Run from the repository root with the venv on PATH (`make bench` does both): `bash tools/bench.sh`.
# (Deliberately not executable: catkin_lint would take an executable file for a ROS program.)
#
# FAST variant (default; minutes: on 2 shared cores ~2.5 min of lics perf + ~4 min of trials without a model,
# most of it DWA running into the 100 s timeout):
#   1. lics perf --json                                   -> build/bench/perf.json
#   2. a handful of generated worlds (lics worlds generate, no BARN folder needed)
#                                                         -> build/bench/worlds
#   3. lics bench, 1 trial per world: fsmt and dwa (safety filter off: their own collision checks), and lics
#      as shipped, through the safety filter (LICS_SAFETY, default on; only if models/lics.pt exists)
#        static plan at 1.4 and 2.0 m/s                   -> build/bench/static, build/bench/lics_static
#        A* plan at 1.4 m/s                               -> build/bench/astar, build/bench/lics_astar
#        lics with the safety filter the other way        -> build/bench/safety
#   4. lics report (tables, report.json, plots)           -> build/bench/report
#   With BARN_DIR=../shared/barn (any BARN folder) the worlds are the first FAST_WORLDS of its test50 split.
#
# FULL variant (`FULL=1 make bench`; the experiments of the model card, hours on a laptop):
#   BARN test50 (BARN_DIR, default ../shared/barn), 3 trials per world and setting:
#     Table I    static plan, 1.2 1.4 1.6 1.8 2.0 m/s, fsmt dwa        -> build/bench/full/static
#                and lics (safety filter on)                           -> build/bench/full/lics_static
#     Table II   A* plan at 1.4 m/s, fsmt dwa                          -> build/bench/full/astar
#                and lics                                              -> build/bench/full/lics_astar
#     Table III  the 16 hardest worlds by the experts' results (from the two runs above, in the report)
#     Ablation   models/lics_{mlp,rnn,lstm,sigma0}.pt as policy lics, static plan, all speeds
#                                                                      -> build/bench/full/ablation_NAME
#     Safety     lics with the safety filter off, every speed (on = Table I)
#                                                                      -> build/bench/full/safety
#   then lics report into build/bench/full/report and the `results` section of models/MODEL_CARD.md (with
#   copies of report.json, tables.md and the PNGs in models/results/, which the card links to), and — when
#   README.md has `<!-- BEGIN results -->` / `<!-- END results -->` markers — Table I and the plot into it.
#   Trial count: 3 policies × 5 speeds × 50 worlds × 3 = 2250 (Table I) + 450 (II) + 750 per ablation model
#   + 750 (safety).
#
# Environment:
#   FULL=1           run the full variant
#   BARN_DIR=DIR     BARN world folder (world_files/, path_files/); fast: first FAST_WORLDS of test50
#   WORKERS=N        worker processes of lics bench (default: all cores)
#   OUT=DIR          output root (default build/bench)
#   MODEL=PATH       LiCS checkpoint (default models/lics.pt)
#   FAST_WORLDS=N    worlds of the fast variant (default 4)
#   SPEEDS=LIST      max speeds of the speed sweep (default fast 1.4,2.0; full 1.2,1.4,1.6,1.8,2.0)
#   TRIALS=N         trials per world and setting (default fast 1; full 3)
#   ABLATIONS=LIST   full: ablation checkpoints as NAME=PATH,... (default lics_mlp=models/lics_mlp.pt,
#                    lics_rnn=models/lics_rnn.pt, lics_lstm=models/lics_lstm.pt, lics_sigma0=models/lics_sigma0.pt;
#                    missing files are skipped with a message)
#   MODEL_CARD=PATH  full: the model card whose `results` section the report fills (default
#                    models/MODEL_CARD.md; MODEL_CARD= to leave it alone)
#   RESUME=1         skip a run whose results.json already exists (a FULL run interrupted half-way)
#   POLICIES=LIST    override the policies of Tables I/II (default fsmt,dwa + lics when the model exists)
#   LICS_SAFETY=on|off  the safety filter of the lics rows (default on, as lics_node runs on the robot: the
#                    report's Tables I-III and ablation show that setting, the safety table both)
#   PERF=0           skip lics perf
set -euo pipefail

command -v lics >/dev/null || { echo "bench.sh: 'lics' is not on PATH (run 'make bench', or put .venv/bin on PATH)" >&2; exit 2; }

FULL=${FULL:-0}
OUT=${OUT:-build/bench}
WORKERS=${WORKERS:-$(nproc 2>/dev/null || echo 1)}
MODEL=${MODEL:-models/lics.pt}
RESUME=${RESUME:-0}
FAILED=()

say() { printf '\n[bench] %s\n' "$*" >&2; }

# run_bench DIR ARGS...: one lics bench run into DIR (skipped with RESUME=1 when DIR/results.json exists)
run_bench() {
  local dir=$1; shift
  if [ "$RESUME" = 1 ] && [ -s "$dir/results.json" ]; then
    say "RESUME=1: keeping $dir/results.json"
    return 0
  fi
  say "lics bench $* --workers $WORKERS --out $dir"
  local t0=$SECONDS
  if lics bench "$@" --workers "$WORKERS" --out "$dir" --no-progress; then
    say "$dir done in $((SECONDS - t0)) s"
  else
    say "FAILED: lics bench $* --out $dir"
    FAILED+=("$dir")
  fi
}

if [ "$FULL" = 1 ]; then
  OUT=$OUT/full
  BARN_DIR=${BARN_DIR:-../shared/barn}
  [ -d "$BARN_DIR" ] || { echo "bench.sh: FULL=1 needs the BARN worlds: BARN_DIR=$BARN_DIR is not a folder" >&2; exit 2; }
  SPEEDS=${SPEEDS:-1.2,1.4,1.6,1.8,2.0}
  TRIALS=${TRIALS:-3}
  WORLD_ARGS=(--worlds "$BARN_DIR" --split test50)
else
  SPEEDS=${SPEEDS:-1.4,2.0}
  TRIALS=${TRIALS:-1}
  FAST_WORLDS=${FAST_WORLDS:-4}
  if [ -n "${BARN_DIR:-}" ]; then
    WORLD_ARGS=(--worlds "$BARN_DIR" --split test50 --limit "$FAST_WORLDS")
  else
    # generated worlds of the BARN distribution (seed far from any training world) written once, shared by all runs
    lics worlds generate --out "$OUT/worlds" --count "$FAST_WORLDS" --seed 5000 >&2
    WORLD_ARGS=(--worlds "$OUT/worlds" --split all)
  fi
fi
mkdir -p "$OUT"

if [ "${PERF:-1}" = 1 ]; then
  say "lics perf --json > $OUT/perf.json"
  if ! lics perf --json > "$OUT/perf.json"; then
    say "FAILED: lics perf reported an error (see $OUT/perf.json)"
    FAILED+=("perf")
  fi
fi

HAVE_LICS=0
if [ -f "$MODEL" ]; then
  HAVE_LICS=1
else
  say "no $MODEL: no lics runs (train one with tools/reproduce.sh or 'lics train')"
fi
if [ -n "${POLICIES:-}" ]; then
  MAIN=$POLICIES
elif [ "$HAVE_LICS" = 1 ]; then
  MAIN=lics,fsmt,dwa
else
  MAIN=fsmt,dwa
fi
LICS_SAFETY=${LICS_SAFETY:-on}
case "$LICS_SAFETY" in on) OTHER_SAFETY=off ;; off) OTHER_SAFETY=on ;;
  *) echo "bench.sh: LICS_SAFETY=$LICS_SAFETY must be on or off" >&2; exit 2 ;; esac
# lics runs apart from the experts: through the safety filter (LICS_SAFETY), the experts without it
RUN_LICS=0
EXPERTS=()
IFS=',' read -r -a POLS <<< "$MAIN"
for pol in "${POLS[@]}"; do
  if [ "$pol" = lics ]; then RUN_LICS=$HAVE_LICS; else EXPERTS+=("$pol"); fi
done
EXPERT_LIST=$(IFS=','; echo "${EXPERTS[*]}")
LICS_RUN=(--policy lics --policy-opt "lics:model=$MODEL" --safety "$LICS_SAFETY")

COMMON=("${WORLD_ARGS[@]}" --trials "$TRIALS")
RESULTS=()
LABELS=()

if [ -n "$EXPERT_LIST" ]; then
  # Table I: static plan, speed sweep; Table II (and III): A* at 1.4 m/s
  run_bench "$OUT/static" "${COMMON[@]}" --policy "$EXPERT_LIST" --planner static --speeds "$SPEEDS"
  run_bench "$OUT/astar" "${COMMON[@]}" --policy "$EXPERT_LIST" --planner astar --speeds 1.4
  RESULTS+=("$OUT/static" "$OUT/astar")
fi

if [ "$RUN_LICS" = 1 ]; then
  run_bench "$OUT/lics_static" "${COMMON[@]}" "${LICS_RUN[@]}" --planner static --speeds "$SPEEDS"
  run_bench "$OUT/lics_astar" "${COMMON[@]}" "${LICS_RUN[@]}" --planner astar --speeds 1.4
  # the safety filter the other way, same speeds
  run_bench "$OUT/safety" "${COMMON[@]}" --policy lics --policy-opt "lics:model=$MODEL" --planner static \
    --speeds "$SPEEDS" --safety "$OTHER_SAFETY"
  RESULTS+=("$OUT/lics_static" "$OUT/lics_astar" "$OUT/safety")
fi

if [ "$FULL" = 1 ] && [ "$RUN_LICS" = 1 ]; then
  # the run-time additions: the network without the stall recovery, and without the escape memory as well
  run_bench "$OUT/lics_norecovery" "${COMMON[@]}" "${LICS_RUN[@]}" --policy-opt lics:recovery=false \
    --planner static --speeds "$SPEEDS"
  REACTIVE=(--policy-opt lics:recovery=false --policy-opt lics:escape=false --planner static --speeds "$SPEEDS")
  run_bench "$OUT/lics_reactive" "${COMMON[@]}" "${LICS_RUN[@]}" "${REACTIVE[@]}"
  # the stall recovery without the escape memory's way out (FSMT-style rotation only)
  run_bench "$OUT/lics_unguided" "${COMMON[@]}" "${LICS_RUN[@]}" --policy-opt lics:guided_recovery=false \
    --planner static --speeds "$SPEEDS"
  RESULTS+=("$OUT/lics_norecovery" "$OUT/lics_reactive" "$OUT/lics_unguided")
  LABELS+=(--label "$OUT/lics_norecovery=lics_norecovery" --label "$OUT/lics_reactive=lics_reactive"
           --label "$OUT/lics_unguided=lics_unguided")
  # what noise injection buys the bare network (no escape memory, no recovery), without and with the layer:
  # the σ = 0.25 model against the σ = 0 one
  run_bench "$OUT/lics_reactive_nosafety" "${COMMON[@]}" --policy lics --policy-opt "lics:model=$MODEL" \
    --safety off "${REACTIVE[@]}"
  RESULTS+=("$OUT/lics_reactive_nosafety")
  LABELS+=(--label "$OUT/lics_reactive_nosafety=lics_reactive")
  SIGMA0=${SIGMA0:-models/lics_sigma0.pt}
  if [ -f "$SIGMA0" ]; then
    for s in on off; do
      run_bench "$OUT/lics_sigma0_reactive_$s" "${COMMON[@]}" --policy lics --policy-opt "lics:model=$SIGMA0" \
        --safety "$s" "${REACTIVE[@]}"
      RESULTS+=("$OUT/lics_sigma0_reactive_$s")
      LABELS+=(--label "$OUT/lics_sigma0_reactive_$s=lics_sigma0_reactive")
    done
  fi
fi

if [ "$FULL" = 1 ]; then
  ABLATIONS=${ABLATIONS:-lics_mlp=models/lics_mlp.pt,lics_rnn=models/lics_rnn.pt,lics_lstm=models/lics_lstm.pt,lics_sigma0=models/lics_sigma0.pt}
  IFS=',' read -r -a ABL <<< "$ABLATIONS"
  for item in "${ABL[@]}"; do
    name=${item%%=*}
    path=${item#*=}
    if [ ! -f "$path" ]; then
      say "ablation $name: no $path, skipped (train it with tools/reproduce.sh)"
      continue
    fi
    run_bench "$OUT/ablation_$name" "${COMMON[@]}" --policy lics --policy-opt "lics:model=$path" \
      --safety "$LICS_SAFETY" --planner static --speeds "$SPEEDS"
    RESULTS+=("$OUT/ablation_$name")
    LABELS+=(--label "$OUT/ablation_$name=$name")
  done
fi

# the report over every run that produced results
HAVE=()
for d in "${RESULTS[@]}"; do
  [ -s "$d/results.json" ] && HAVE+=("$d")
done
REPORT_LABELS=()
for ((i = 0; i < ${#LABELS[@]}; i += 2)); do
  dir=${LABELS[i + 1]%%=*}
  [ -s "$dir/results.json" ] && REPORT_LABELS+=("${LABELS[i]}" "${LABELS[i + 1]}")
done
if [ ${#HAVE[@]} -eq 0 ]; then
  say "no benchmark produced results; no report"
  exit 1
fi
CARD_ARGS=()
if [ "$FULL" = 1 ]; then
  MODEL_CARD=${MODEL_CARD-models/MODEL_CARD.md}
  [ -n "$MODEL_CARD" ] && CARD_ARGS=(--model-card "$MODEL_CARD" --section results)
fi
# the README's results section gets the headline (Table I + plot) when it has the markers
if [ ${#CARD_ARGS[@]} -gt 0 ] && grep -q '<!-- BEGIN results -->' README.md 2>/dev/null; then
  CARD_ARGS+=(--readme README.md)
fi
say "lics report --results ${HAVE[*]} ${REPORT_LABELS[*]} --safety-main $LICS_SAFETY --out $OUT/report ${CARD_ARGS[*]}"
if ! lics report --results "${HAVE[@]}" "${REPORT_LABELS[@]}" --safety-main "$LICS_SAFETY" --out "$OUT/report" \
    "${CARD_ARGS[@]}"; then
  FAILED+=("report")
fi

if [ ${#FAILED[@]} -gt 0 ]; then
  say "make bench: FAILED: ${FAILED[*]}"
  exit 1
fi
say "make bench: done; tables in $OUT/report/tables.md, numbers in $OUT/report/report.json"
