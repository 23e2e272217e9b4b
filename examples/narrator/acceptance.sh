#!/usr/bin/env bash
# Stage 3's acceptance set (issue "ActNarrator stage 3"), end to end and resumable: every
# step is skipped when its output is complete, and an interrupted training resumes from
# its run folder's checkpoint, so the script can be run again after an interruption (or
# in a later session) and goes on where it stopped.
#
#   prep        simulate 22 participants × 4 min (seed 11, no video or audio), ingest,
#               import the simulator's script as the experts' intervals, export
#               (DIR/{raw,store,shards})
#   folds       per XS fold: the stage-1 tokenizer trained without the fold's subject
#               (DIR/tok-<fold>: 10 epochs at most, the plateau schedule halving the rate
#               after 3 flat epochs), its tokens (DIR/tokens-<fold>), and the narrator in
#               its default configuration (DIR/nar-<fold>), whose report.json holds the
#               test captions' BERTScore, retrieval and closed-set Macro-F1
#   collect     copy the small result files (report.json, config.json, metrics.jsonl,
#               captions.jsonl; no weights) to RESULTS (default docs/results/narrator)
#
# Usage: examples/narrator/acceptance.sh DIR [prep|folds|collect] …   (default: all three)
#   FOLDS="P03 P01 P02"   NARRATOR_ARGS: further flags of `train narrator` (e.g. "--joint")
#   TOKENIZER_SEEDS="0 1 2": train each fold's tokenizer at every seed and give the
#     narrator the tokens validation prefers (`eval tokens`: the nearest training
#     caption's validation Macro-F1; DIR/tokens-FOLD.chosen says which). Default: seed 0.
#   NARRATOR_NAME: the runs' folder prefix (default nar). The backbone-scaling row:
#     narrated models install gemma3-270m
#     NARRATOR_NAME=nar-gemma NARRATOR_ARGS="--lm $HOME/.cache/narrated/models/gemma3-270m/files/gemma-3-270m-q4_k_m.gguf --caption-end eos" \
#       examples/narrator/acceptance.sh DIR prep folds collect
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
bin="${NARRATED:-$root/target/debug/narrated}"
dir="${1:?usage: acceptance.sh DIR [prep|folds|collect] …}"
shift
mkdir -p "$dir"
dir="$(cd "$dir" && pwd)"
folds="${FOLDS:-P03 P01 P02}"
tokenizer_seeds="${TOKENIZER_SEEDS:-0}"
# shellcheck source=examples/lib/train.sh
source "$root/examples/lib/train.sh"

prep() {
  if [ ! -f "$dir/raw/.complete" ]; then
    rm -rf "$dir/raw"
    timed simulate "$bin" -q simulate --participants 22 --minutes 4 --seed 11 --no-video \
      --no-audio --out "$dir/raw" >/dev/null
    touch "$dir/raw/.complete"
  fi
  if [ ! -f "$dir/store/.complete" ]; then
    rm -rf "$dir/store"
    timed ingest "$bin" -q ingest "$dir"/raw/P* --out "$dir/store" --no-transcribe
    for s in "$dir"/raw/P*; do
      "$bin" -q annotations import --format truth --annotator simulator \
        "$dir/store/$(basename "$s")" "$s/truth.json"
    done
    touch "$dir/store/.complete"
  fi
  if [ ! -f "$dir/shards/index.json" ]; then
    rm -rf "$dir/shards"
    timed export "$bin" -q export "$dir/store" --out "$dir/shards"
  fi
}

# A fold's tokenizer and tokens at one seed (seed 0 keeps the one-seed names).
tokenizer() { # FOLD SEED
  local fold="$1" seed="$2" tag=""
  [ "$seed" = 0 ] || tag="-s$seed"
  train "$dir/tok-$fold$tag" "tokenizer $fold$tag" tokenizer --data "$dir/shards" \
    --split "xs:fold=$fold" --epochs 10 --lr-factor 0.5 --lr-patience 3 --seed "$seed"
  if [ ! -f "$dir/tokens-$fold$tag/tokens.json" ]; then
    rm -rf "$dir/tokens-$fold$tag"
    timed "tokens $fold$tag" "$bin" -q tokenize --model "$dir/tok-$fold$tag" --data "$dir/shards" \
      --out "$dir/tokens-$fold$tag"
  fi
}

# The tokens a fold's narrator reads. With one seed, that seed's. With several
# (TOKENIZER_SEEDS), every seed's tokenizer is trained and its tokens scored by `eval
# tokens`; the seed whose nearest training caption has the highest validation Macro-F1
# (classes present) is chosen — validation only, as the other choices of a fold — and
# DIR/tokens-FOLD.chosen names it.
chosen_tokens() { # FOLD → prints the tokens folder
  local fold="$1" seed tag best="" best_f1=-1 f1
  for seed in $tokenizer_seeds; do
    tokenizer "$fold" "$seed" >&2
    tag=""
    [ "$seed" = 0 ] || tag="-s$seed"
    [ "$tokenizer_seeds" = "$seed" ] && { echo "$dir/tokens-$fold$tag"; return; }
    [ -f "$dir/evidence-$fold$tag.json" ] || "$bin" -q eval tokens --tokens "$dir/tokens-$fold$tag" \
      --data "$dir/shards" --split "xs:fold=$fold" --results "$dir/evidence-$fold$tag.json" >&2
    f1=$(python3 -c 'import json, sys; print(json.load(open(sys.argv[1]))["details"]["validation"]["nearest"]["closed_set"]["macro_f1_present"])' \
      "$dir/evidence-$fold$tag.json")
    if python3 -c 'import sys; sys.exit(not float(sys.argv[1]) > float(sys.argv[2]))' "$f1" "$best_f1"; then
      best="$dir/tokens-$fold$tag" best_f1="$f1"
    fi
  done
  echo "$best (validation nearest-caption Macro-F1 $best_f1 of seeds $tokenizer_seeds)" >"$dir/tokens-$fold.chosen"
  echo "$best"
}

folds() {
  "$bin" -q models install minilm smollm2 >/dev/null
  local fold tokens
  for fold in $folds; do
    tokens="$(chosen_tokens "$fold")"
    # shellcheck disable=SC2086 # NARRATOR_ARGS is a list of flags
    train "$dir/${NARRATOR_NAME:-nar}-$fold" "${NARRATOR_NAME:-nar} $fold" narrator --tokens "$tokens" \
      --data "$dir/shards" --split "xs:fold=$fold" ${NARRATOR_ARGS:-}
  done
}

collect() {
  local dest="${RESULTS:-$root/docs/results/narrator}" run f
  for run in "$dir"/tok-* "$dir"/nar-* "$dir"/evidence-*.json "$dir"/tokens-*.chosen; do
    case "$run" in *.json | *.chosen) [ -f "$run" ] && cp "$run" "$dest/"; continue ;; esac
    [ -f "$run/report.json" ] || continue
    mkdir -p "$dest/$(basename "$run")"
    for f in report.json config.json metrics.jsonl captions.jsonl; do
      [ -f "$run/$f" ] && cp "$run/$f" "$dest/$(basename "$run")/"
    done
  done
  [ -f "$dir/times.log" ] && cp "$dir/times.log" "$dest/"
  echo "results in $dest"
}

steps=("$@")
[ ${#steps[@]} -gt 0 ] || steps=(prep folds collect)
for step in "${steps[@]}"; do
  case "$step" in
    prep | folds | collect) "$step" ;;
    *) echo "unknown step $step (prep, folds, collect)" >&2; exit 2 ;;
  esac
done
