#!/usr/bin/env bash
# The bundled default job, end to end: simulate, ingest, transcribe, weak-label and export
# sessions, build a session store from real smart-watch recordings, train the stage-1
# tokenizer and tokenize, train the stage-2 segmenter and segment, train the stage-3
# narrator and narrate the recordings (captions and classes per event), release, map narrations
# through the taxonomy, and run every benchmark metric on the example predictions. Outputs
# go to out/demo/.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=target/debug/narrated
out=out/demo
mkdir -p "$out/store" "$out/results"
rm -rf "$out/store/basicmotions_demo"

echo "== simulate three 3-minute raw sessions (15 IMUs, video, audio, truth); P03 is the new recording narrated at the end"
rm -rf "$out/raw"
"$bin" simulate --participants 3 --minutes 3 --seed 7 --format both --out "$out/raw"

echo; echo "== ingest them: synchronize every stream, resample onto one 30 Hz grid, transcribe"
"$bin" -q models install minilm whisper-tiny-en-ct2 >/dev/null
rm -rf "$out/store/P01_s1" "$out/store/P02_s1" "$out/store/P03_s1"
"$bin" ingest "$out/raw/P01_s1" "$out/raw/P02_s1" --out "$out/store"
"$bin" info "$out/store/P01_s1"

echo; echo "== the transcripts scored against the words the participants spoke"
"$bin" transcribe "$out/store/P01_s1" "$out/store/P02_s1" --truth-from "$out/raw"

echo; echo "== weak labels (IMU, video), scored against the script"
"$bin" weak-label "$out/store/P01_s1" "$out/store/P02_s1" --truth-from "$out/raw"

echo; echo "== the simulator's script as the experts' intervals (annotations import --format truth)"
for s in P01_s1 P02_s1; do
  "$bin" annotations import --format truth --annotator simulator "$out/store/$s" "$out/raw/$s/truth.json"
done
"$bin" annotations validate "$out/store/P01_s1" | tail -1

echo; echo "== session store from examples/data/basicmotions-excerpt.ts"
session=$(scripts/cargo.sh run -q --locked --example basicmotions_session -- examples/data/basicmotions-excerpt.ts "$out/store")
"$bin" info "$session"

echo; echo "== export every session of the store to Arrow shards"
rm -rf "$out/shards"
"$bin" export "$out/store" --out "$out/shards"

echo; echo "== ActNarrator stage 1: train the Spectral VQ-VAE tokenizer on the simulated sessions, tokenize them"
rm -rf "$out/shards-30hz" "$out/tokenizer" "$out/tokens"
"$bin" -q export "$out/store/P01_s1" "$out/store/P02_s1" --out "$out/shards-30hz"
"$bin" train tokenizer --data "$out/shards-30hz" --split none --epochs 4 --out "$out/tokenizer"
"$bin" tokenize --model "$out/tokenizer" --data "$out/shards-30hz" --out "$out/tokens"

echo; echo "== ActNarrator stage 2: train the event segmenter on the tokens and the experts' intervals, segment"
rm -rf "$out/segmenter" "$out/segments"
"$bin" train segmenter --tokens "$out/tokens" --data "$out/shards-30hz" --split none --quick --out "$out/segmenter"
"$bin" segment --model "$out/segmenter" --tokens "$out/tokens" --out "$out/segments"
head -3 "$out/segments/P01_s1.jsonl" | cut -c1-120

echo; echo "== ActNarrator stages 2 + 3 jointly, from that segmenter: a Q-Former on its encoder, into frozen SmolLM2-135M, captions the events"
"$bin" -q models install smollm2 >/dev/null
rm -rf "$out/narrator" "$out/narrated"
"$bin" train narrator --tokens "$out/tokens" --data "$out/shards-30hz" --split none --quick \
  --joint "$out/segmenter" --out "$out/narrator"

echo; echo "== narrate the new raw recording P03: ingested into the store, tokenized, segmented, captioned"
"$bin" narrate "$out/raw/P03_s1" --store "$out/store" --model "$out/narrator" --out "$out/narrated"
python3 - "$out/narrated/P03_s1.jsonl" <<'PY'
import json, sys
for line in list(open(sys.argv[1]))[:5]:
    r = json.loads(line)
    print("%7.1f-%6.1f s  %-8s %s" % (r["start"], r["end"], r["class_key"], r["caption"]))
PY

echo; echo "== a public release of those shards, then its verification"
rm -rf "$out/release"
mkdir -p "$out/lab"
"$bin" release "$out/shards" --version 0.1.0 --out "$out/release" --pseudonym-key "$out/lab/release.key"
"$bin" release verify "$out/release"

echo; echo "== taxonomy mapping of a few narrations"
"$bin" taxonomy map "now I'm getting a glass of water" "picking up the cup from the table" \
  "getting up from the sofa" "sipping tea" "humming a tune"

echo; echo "== benchmark metrics on examples/eval"
"$bin" eval detection --gt examples/eval/gt.jsonl --pred examples/eval/pred.jsonl \
  --bootstrap 1000 --results "$out/results/detection.json"
"$bin" eval classes --gt examples/eval/classes_gt.jsonl --pred examples/eval/classes_pred.jsonl \
  --held-out walk,sit,jump --confusion "$out/results/confusion" --results "$out/results/classes.json"
"$bin" eval captions --gt examples/eval/captions_gt.jsonl --pred examples/eval/captions_pred.jsonl \
  --results "$out/results/captions.json"
"$bin" eval retrieval --pool examples/eval/pool.json --queries examples/eval/queries.jsonl \
  --results "$out/results/retrieval.json"
"$bin" eval qa --items examples/eval/qa.jsonl --results "$out/results/qa.json"

echo
echo "outputs:"
echo "  raw sessions       $out/raw/P0{1,2}_s1 (imu/*.csv, imu.mcap, video.mp4, audio.wav, sensors.toml, session.toml, truth.json)"
echo "  ingested sessions  $out/store/P0{1,2}_s1 (imu.arrow, transcript.arrow, weak_labels.arrow, annotations/, audio.wav, video.json, sync.json, report/)"
echo "  session store      $session"
echo "  release            $out/release (data/*/all-00000-of-00001.parquet, splits/*.json, README.md, croissant.json, manifest-sha256.txt; key in $out/lab/)"
echo "  shards             $out/shards (index.json, shard-*/{sessions,imu,intervals,transcript,weak_labels}.arrow)"
echo "  results (JSON)     $out/results/{detection,classes,captions,retrieval,qa}.json"
echo "  confusion matrix   $out/results/confusion.{csv,svg}"
echo "  tokenizer run      $out/tokenizer (model.safetensors, config.json, metrics.jsonl, loss_curve.svg, report.json)"
echo "  motion tokens      $out/tokens/tokens.arrow (one token per 2 s chunk per position)"
echo "  segmenter run      $out/segmenter (model.safetensors, config.json, metrics.jsonl, loss_curve.svg, map_curve.svg, report.json)"
echo "  event timelines    $out/segments/<session>.jsonl (start, end, score, identity; eval detection reads them)"
echo "  model run          $out/narrator (both stages, trained jointly: model.safetensors, config.json, metrics.jsonl, bertscore_curve.svg, report.json; segmenter/ its stage 2 as a segmenter run)"
echo "  narrated timelines $out/narrated/<session>.jsonl (events with caption, class_key; predictions.arrow in the store)"
