# The two commands of this project. Both do all set-up on a fresh machine (idempotent,
# quiet when everything is there): see scripts/setup.sh.
#
#   make demo   the main job on the bundled default (outputs in out/demo/)
#   make test   formatting, clippy (warnings are errors), the whole test suite

CARGO := scripts/cargo.sh

.PHONY: demo test setup test-deps build fmt bench-transcribe bench-transcribe-sessions bench-tokenizer bench-segmenter bench-sync bench-fuzz bench-lm-decode bench-narrator-step bench-narrate bench-closed-set

demo: setup build
	@scripts/demo.sh

test: test-deps
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --workspace --all-targets --locked -- -D warnings
	@$(CARGO) build --locked -q
	@target/debug/narrated -q models install minilm whisper-tiny-en-ct2 smollm2 gemma3-270m hapt >/dev/null
	@# nextest runs one test per core; each libtorch test then gets one intra-op thread
	@# (OMP_NUM_THREADS), since two processes of two spinning OpenMP threads each on two
	@# cores run over three times slower than one thread each (see docs/notes/experiments.md).
	@if command -v cargo-nextest >/dev/null 2>&1; then \
	  OMP_NUM_THREADS=$${OMP_NUM_THREADS:-1} $(CARGO) nextest run --workspace --all-targets --locked --no-tests=fail $${NEXTEST_PROFILE:+--profile $$NEXTEST_PROFILE}; \
	else \
	  OMP_NUM_THREADS=$${OMP_NUM_THREADS:-1} $(CARGO) test --workspace --all-targets --locked; \
	fi
	$(CARGO) test --workspace --doc --locked

build:
	@$(CARGO) build --locked -q

setup:
	@scripts/setup.sh build

test-deps:
	@scripts/setup.sh test

fmt:
	$(CARGO) fmt --all

# Transcription speed against faster-whisper (pinned in benches/requirements.txt). The dev
# profile suffices: whisper.cpp itself is always built with -O3, and the Rust around it
# is not on the hot path — a separate release build would cost 15 minutes here.
bench-transcribe: setup build
	@python3 -m pip install --disable-pip-version-check -q -r benches/requirements.txt 2>&1 | grep -v "as the 'root' user" || true
	@target/debug/narrated -q models install whisper-tiny-en-ct2 >/dev/null
	$(CARGO) bench --bench transcribe --profile dev --locked

# tests/transcribe.rs's simulated-session acceptance over five simulation seeds, per engine.
bench-transcribe-sessions: setup build
	@target/debug/narrated -q models install whisper-tiny-en-ct2 >/dev/null
	@scripts/bench_transcribe_sessions.sh

# Tokenizer training and tokenization speed against the same architecture in PyTorch
# (the reference venv's torch 2.13.0, set up by test-deps).
bench-tokenizer: test-deps build
	$(CARGO) bench --bench tokenizer --profile dev --locked

# A stage-2 training step against the same architecture and set loss in PyTorch 2.13
# (benches/segmenter_peer.py, the reference venv set up by test-deps).
bench-segmenter: test-deps build
	$(CARGO) bench --bench segmenter --profile dev --locked

# Stage 3's caption decoding, one prompt at a time and in left-padded batches, against
# transformers' generate on the same GGUF (benches/lm_decode_peer.py, the reference venv).
bench-lm-decode: test-deps build
	$(CARGO) bench --bench lm_decode --profile dev --locked

# One stage-3 training step (Q-Former into frozen SmolLM2-135M, both prompt layouts)
# against the same model in PyTorch (benches/narrator_step_peer.py, the reference venv).
bench-narrator-step: test-deps build
	$(CARGO) bench --bench narrator_step --profile dev --locked

# The closed-set baselines (DeepConvLSTM, TinyHAR) against the same networks in PyTorch
# (benches/closed_set_peer.py) on the same windows: step time and test Macro-F1.
bench-closed-set: test-deps build
	$(CARGO) bench --bench closed_set --profile dev --locked

# `narrated narrate` on a simulated 60-minute, 15-sensor session from the store, with the
# models `make demo` trained (scripts/bench_narrate.sh; the issue's bound: 3 min on 2 cores),
# and its captioning of the session's scripted intervals against transformers' generate on
# the same inputs (benches/narrate.rs, benches/narrate_peer.py, the reference venv).
bench-narrate: setup test-deps build
	@scripts/bench_narrate.sh

# Synchronization accuracy against the simulator's truth over 90 sessions (seeds 100–109 at
# 4, 10 and 30 minutes, 3 participants each): error distributions, sessions in target,
# calibration of the stated uncertainty, silent misses. The sessions are simulated once
# into target/bench-data/sync/ (~30 min on 2 cores), later runs only ingest (~10 min).
bench-sync: setup build
	$(CARGO) bench --bench sync --profile dev --locked

# A million mutated inputs across every reader of outside and store files (DOT CSV,
# generic CSV, MCAP, EAF, TextGrid, interval CSV and JSON lines, truth, session.json,
# sync.json, imu.arrow, taxonomy, sensor maps, narrate's --intervals): parsed or refused naming the file, never a
# panic or a hang. The test suite runs 4,000 of the same cases.
bench-fuzz: test-deps build
	$(CARGO) bench --bench fuzz --profile dev --locked
