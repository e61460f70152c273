# tools/reproduce.sh — the whole pipeline: demonstrations → models → ONNX → full benchmark → model card.
#
#   bash tools/reproduce.sh                   # from the repository root, after `make setup`
#   BARN_DIR=/data/barn WORKERS=16 bash tools/reproduce.sh
#   STEPS=bench bash tools/reproduce.sh       # only re-run the benchmark + report with the models in models/
#
# (Not executable on purpose, like tools/bench.sh: catkin_lint.) Long: hours on a laptop — recording 250 worlds
# twice, five trainings and ~6000 benchmark trials. Every step prints / writes JSON; the summaries land in
# $LOGS (default models/reproduce/) so the model card can quote them.
#
# Steps (STEPS=record,dataset,train,export,bench selects; default all, in this order):
#   record   FSMT demonstrations with execution noise σ = 0.25 (the paper's) and σ = 0 (the ablation) on the
#            `train` split of the BARN worlds (the 250 that are not test50), TRIALS_PER_WORLD successful
#            collision-free trials per world, 2 m/s, 3.14 rad/s, L = 2 m, once with the A* plan (lics record's
#            defaults) and once with the static straight plan (Table I's setting; the bags carry the escape
#            memory's guide on /lics/guide_plan):
#              lics record --expert fsmt --noise 0.25 --worlds $BARN_DIR --split train --trials 4 \
#                  --workers $WORKERS --out data/demos/sigma0.25/barn
#              lics record ... --planner static --out data/demos/static_sigma0.25/barn
#            With GEN_WORLDS=N, also N generated worlds of the same distribution (indices 1000…, seed 100000,
#            disjoint from test50 and from the fast bench's worlds) recorded the same way into …/gen.
#            Re-running continues an interrupted recording (existing bags are kept).
#   dataset  each demonstration folder → one .npz (the JSON summary — samples, bags, worlds — into $LOGS);
#            every model trains on the A* and the static-plan data of its σ together.
#   train    lics train, validation = VAL_FRAC of the training worlds (never test50), best checkpoint kept:
#              models/lics.pt         transformer, σ = 0.25   (the shipped model)
#              models/lics_mlp.pt     mlp,         σ = 0.25   (ablation: architecture)
#              models/lics_rnn.pt     rnn,         σ = 0.25
#              models/lics_lstm.pt    lstm,        σ = 0.25
#              models/lics_sigma0.pt  transformer, σ = 0      (ablation: noise injection)
#            Each writes NAME.log.json (loss history, time) and NAME.loss.png next to it.
#   export   lics export --model models/NAME.pt --onnx for every model (make_lics uses NAME.onnx next to NAME.pt).
#   bench    FULL=1 bash tools/bench.sh: Tables I–III, ablation and safety on test50 (3 trials per world) and
#            lics report into the `results` section of models/MODEL_CARD.md (see tools/bench.sh).
#
# Environment:
#   BARN_DIR=DIR          BARN worlds (world_files/, path_files/) (default ../shared/barn)
#   WORKERS=N             processes for recording / benchmarking (default: all cores)
#   EPOCHS=N              training epochs (default 8, the shipped model's)
#   TRAIN_ARGS="..."      extra lics train flags for every model (e.g. "--batch 512 --lr 5e-4 --device cuda")
#   VAL_FRAC=F            fraction of the training worlds held out for validation (default 0.1)
#   TRIALS_PER_WORLD=N    successful demonstrations per world and plan (default 4)
#   GEN_WORLDS=N          add N generated training worlds (default 0: BARN train split only)
#   ARCHS="mlp rnn lstm"  ablation architectures (default all three)
#   DATA=DIR              demonstrations root (default data)
#   MODELS=DIR            where the checkpoints go (default models)
#   LOGS=DIR              JSON summaries (default $MODELS/reproduce)
#   MODEL_CARD=PATH       model card the report fills (default models/MODEL_CARD.md; empty = none)
#   RESUME=1              continue interrupted trainings (--resume) and keep finished benchmark runs
set -euo pipefail

command -v lics >/dev/null || { echo "reproduce.sh: 'lics' is not on PATH (source .venv/bin/activate after make setup)" >&2; exit 2; }

BARN_DIR=${BARN_DIR:-../shared/barn}
WORKERS=${WORKERS:-$(nproc 2>/dev/null || echo 1)}
EPOCHS=${EPOCHS:-8}
TRAIN_ARGS=${TRAIN_ARGS:-}
VAL_FRAC=${VAL_FRAC:-0.1}
TRIALS_PER_WORLD=${TRIALS_PER_WORLD:-4}
GEN_WORLDS=${GEN_WORLDS:-0}
ARCHS=${ARCHS:-mlp rnn lstm}
DATA=${DATA:-data}
MODELS=${MODELS:-models}
LOGS=${LOGS:-$MODELS/reproduce}
RESUME=${RESUME:-0}
STEPS=${STEPS:-record,dataset,train,export,bench}
SIGMAS=(0.25 0)

[ -d "$BARN_DIR" ] || { echo "reproduce.sh: BARN_DIR=$BARN_DIR is not a folder of BARN worlds" >&2; exit 2; }
mkdir -p "$LOGS" "$MODELS"
step() { case ",$STEPS," in *,"$1",*) return 0 ;; esac; return 1; }
say() { printf '\n[reproduce %s] %s\n' "$(date +%H:%M:%S)" "$*" >&2; }
# run NAME CMD...: runs CMD, echoes it, saves its stdout (a JSON summary) as $LOGS/NAME.json
run() {
  local name=$1; shift
  say "$*"
  "$@" > "$LOGS/$name.json.tmp"
  mv "$LOGS/$name.json.tmp" "$LOGS/$name.json"
  { printf '%s\n' "$*"; } >> "$LOGS/commands.txt"
}

T0=$SECONDS

if step record; then
  if [ "$GEN_WORLDS" -gt 0 ]; then
    lics worlds generate --out "$DATA/gen_worlds" --count "$GEN_WORLDS" --seed 100000 --start-index 1000 >&2
  fi
  for s in "${SIGMAS[@]}"; do
    run "record_sigma${s}_barn" lics record --expert fsmt --noise "$s" --worlds "$BARN_DIR" --split train \
      --trials "$TRIALS_PER_WORLD" --workers "$WORKERS" --out "$DATA/demos/sigma$s/barn" --no-progress
    run "record_static_sigma${s}_barn" lics record --expert fsmt --noise "$s" --worlds "$BARN_DIR" --split train \
      --planner static --trials "$TRIALS_PER_WORLD" --workers "$WORKERS" --out "$DATA/demos/static_sigma$s/barn" \
      --no-progress
    if [ "$GEN_WORLDS" -gt 0 ]; then
      run "record_sigma${s}_gen" lics record --expert fsmt --noise "$s" --worlds "$DATA/gen_worlds" --split all \
        --trials "$TRIALS_PER_WORLD" --workers "$WORKERS" --out "$DATA/demos/sigma$s/gen" --no-progress
    fi
  done
fi

if step dataset; then
  for s in "${SIGMAS[@]}"; do
    run "dataset_sigma$s" lics dataset --data "$DATA/demos/sigma$s" --out "$DATA/demos_sigma$s.npz" \
      --workers "$WORKERS" --no-progress
    run "dataset_static_sigma$s" lics dataset --data "$DATA/demos/static_sigma$s" \
      --out "$DATA/demos_static_sigma$s.npz" --workers "$WORKERS" --no-progress
  done
fi

# train NAME ARCH SIGMA: one model into models/NAME.pt, on the A* and the static-plan data of that σ
train() {
  local name=$1 arch=$2 s=$3 extra=()
  if [ "$RESUME" = 1 ] && [ -f "$MODELS/$name.last.pt" ]; then extra=(--resume); fi
  # shellcheck disable=SC2086  # TRAIN_ARGS is a list of flags
  run "train_$name" lics train --data "$DATA/demos_static_sigma$s.npz" --data "$DATA/demos_sigma$s.npz" \
    --arch "$arch" --epochs "$EPOCHS" --val-frac "$VAL_FRAC" \
    --seed 0 --out "$MODELS/$name.pt" --no-progress "${extra[@]}" $TRAIN_ARGS
}

if step train; then
  train lics transformer 0.25
  for a in $ARCHS; do
    train "lics_$a" "$a" 0.25
  done
  train lics_sigma0 transformer 0
fi

if step export; then
  for m in lics $(for a in $ARCHS; do printf 'lics_%s ' "$a"; done) lics_sigma0; do
    [ -f "$MODELS/$m.pt" ] || { say "no $MODELS/$m.pt to export"; continue; }
    run "export_$m" lics export --model "$MODELS/$m.pt" --onnx --bench
  done
fi

if step bench; then
  ablations=""
  for a in $ARCHS; do ablations="${ablations}lics_$a=$MODELS/lics_$a.pt,"; done
  ablations="${ablations}lics_sigma0=$MODELS/lics_sigma0.pt"
  say "FULL=1 bash tools/bench.sh (BARN_DIR=$BARN_DIR)"
  printf 'FULL=1 BARN_DIR=%s ABLATIONS=%s bash tools/bench.sh\n' "$BARN_DIR" "$ablations" >> "$LOGS/commands.txt"
  FULL=1 BARN_DIR="$BARN_DIR" WORKERS="$WORKERS" MODEL="$MODELS/lics.pt" ABLATIONS="$ablations" RESUME="$RESUME" \
    MODEL_CARD="${MODEL_CARD-models/MODEL_CARD.md}" bash tools/bench.sh
fi

say "done in $(((SECONDS - T0) / 60)) min; summaries in $LOGS/, commands in $LOGS/commands.txt"
