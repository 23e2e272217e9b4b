#!/usr/bin/env bash
# `make bench-transcribe-sessions`: the simulated-session acceptance of `tests/transcribe.rs`
# (pooled WER ≤ 8 %, median word-onset error ≤ 250 ms per session) as a distribution
# over simulation seeds rather than the test's one seed (11): for each seed, six
# participants × 3 min (the test's set-up), ingested once, transcribed by each engine and
# scored against the words spoken. Seeds: the test's 11 and 1–4, not chosen by any result.
# Sessions live in target/bench-data/transcribe-sessions/ (simulated once per seed).
set -euo pipefail
cd "$(dirname "$0")/.."
bin=target/debug/narrated
root=target/bench-data/transcribe-sessions
seeds="${SEEDS:-11 1 2 3 4}"
engines="${ENGINES:-ct2 whispercpp}"
for seed in $seeds; do
  dir="$root/seed$seed"
  if [ ! -f "$dir/.complete" ]; then
    rm -rf "$dir" && mkdir -p "$root"
    "$bin" -q simulate --participants 6 --minutes 3 --seed "$seed" \
      --positions chest,pelvis,wrist_l,wrist_r --no-video --out "$dir/raw" > "$dir.sessions"
    # shellcheck disable=SC2046
    "$bin" -q ingest --no-transcribe $(cat "$dir.sessions") --out "$dir/store" >/dev/null
    touch "$dir/.complete"
  fi
  for engine in $engines; do
    rm -rf "$dir/$engine" && cp -r "$dir/store" "$dir/$engine"
    "$bin" -q transcribe --engine "$engine" --threads 2 --truth-from "$dir/raw" "$dir/$engine"/*/ >/dev/null
  done
done
python3 - "$root" "$seeds" "$engines" <<'PY'
import json, pathlib, statistics, sys
root, seeds, engines = pathlib.Path(sys.argv[1]), sys.argv[2].split(), sys.argv[3].split()
for engine in engines:
    errors = words = 0
    per_seed, medians = [], []
    for seed in seeds:
        e = w = 0
        for q in sorted((root / f"seed{seed}" / engine).glob("*/report/quality.json")):
            t = json.loads(q.read_text())["transcript"]["quality"]
            e += t["substitutions"] + t["deletions"] + t["insertions"]
            w += t["reference_words"]
            medians.append(t["onset_error_median_ms"])
        per_seed.append(f"{seed}: {100 * e / w:.1f} %")
        errors, words = errors + e, words + w
    print(f"{engine:<10} pooled WER {100 * errors / words:.1f} % over {words} words "
          f"({', '.join(per_seed)}); per-session onset medians "
          f"{min(medians):.0f}–{max(medians):.0f} ms (median {statistics.median(medians):.0f})")
PY
