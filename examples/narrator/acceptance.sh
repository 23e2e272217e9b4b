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

folds() {
  "$bin" -q models install minilm smollm2 >/dev/null
  local fold
  for fold in $folds; do
    train "$dir/tok-$fold" "tokenizer $fold" tokenizer --data "$dir/shards" \
      --split "xs:fold=$fold" --epochs 10 --lr-factor 0.5 --lr-patience 3
    if [ ! -f "$dir/tokens-$fold/tokens.json" ]; then
      rm -rf "$dir/tokens-$fold"
      timed "tokens $fold" "$bin" -q tokenize --model "$dir/tok-$fold" --data "$dir/shards" \
        --out "$dir/tokens-$fold"
    fi
    # shellcheck disable=SC2086 # NARRATOR_ARGS is a list of flags
    train "$dir/${NARRATOR_NAME:-nar}-$fold" "${NARRATOR_NAME:-nar} $fold" narrator --tokens "$dir/tokens-$fold" \
      --data "$dir/shards" --split "xs:fold=$fold" ${NARRATOR_ARGS:-}
  done
}

collect() {
  local dest="${RESULTS:-$root/docs/results/narrator}" run f
  for run in "$dir"/tok-* "$dir"/nar-*; do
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
