"""faster-whisper on a WAV file, as the transcription benchmark's peer.

usage: faster_whisper_peer.py WAV CT2_MODEL_DIR BEAM
Prints JSON: {"elapsed_s": best of 3 runs, "words": [{"start", "end", "word"}]}.
2 CPU threads, int8 (faster-whisper's CPU default), Silero VAD, word timestamps.
"""
import json
import sys
import time

from faster_whisper import WhisperModel

wav, model_dir, beam = sys.argv[1], sys.argv[2], int(sys.argv[3])
model = WhisperModel(model_dir, device="cpu", compute_type="int8", cpu_threads=2)
best, words = float("inf"), []
for _ in range(3):
    began = time.perf_counter()
    segments, _info = model.transcribe(
        wav, language="en", beam_size=beam, word_timestamps=True, vad_filter=True
    )
    run = [
        {"start": w.start, "end": w.end, "word": w.word.strip()}
        for s in segments
        for w in s.words
    ]
    best = min(best, time.perf_counter() - began)
    words = run
print(json.dumps({"elapsed_s": best, "words": words}))
