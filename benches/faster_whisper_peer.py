"""faster-whisper on WAV files, as the transcription benchmark's peer.

usage: faster_whisper_peer.py CT2_MODEL_DIR BEAM WAV...
Prints JSON: [{"elapsed_s", "words": [{"start", "end", "word"}]}, ...], one per WAV.
2 CPU threads, int8 (faster-whisper's CPU default), Silero VAD, word timestamps, and
otherwise faster-whisper's defaults (previous-text prompt, temperature fallback). One
untimed run of the first file first, so no file pays for the model's warm-up.
"""
import json
import sys
import time

from faster_whisper import WhisperModel

model_dir, beam, wavs = sys.argv[1], int(sys.argv[2]), sys.argv[3:]
model = WhisperModel(model_dir, device="cpu", compute_type="int8", cpu_threads=2)


def run(wav):
    segments, _info = model.transcribe(
        wav, language="en", beam_size=beam, word_timestamps=True, vad_filter=True
    )
    return [
        {"start": w.start, "end": w.end, "word": w.word.strip()}
        for s in segments
        for w in s.words
    ]


run(wavs[0])
out = []
for wav in wavs:
    began = time.perf_counter()
    words = run(wav)
    out.append({"elapsed_s": time.perf_counter() - began, "words": words})
print(json.dumps(out))
