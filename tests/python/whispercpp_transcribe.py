"""Transcribes a WAV with whisper.cpp (the pywhispercpp wheel) from a ggml model file and
prints the text: an independent loader for the CT2 → ggml converter's output."""
import sys

from pywhispercpp.model import Model

model = Model(sys.argv[1], n_threads=2, print_progress=False, print_realtime=False)
print(" ".join(s.text.strip() for s in model.transcribe(sys.argv[2])))
