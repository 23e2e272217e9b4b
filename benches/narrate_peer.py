"""The transformers peer of `benches/narrate.rs`: the captions of a trained narrator's
events decoded the plain PyTorch way. It is given each event's whole input embeddings
(the prompt's text embeddings with the Q-Former's semantic tokens in place, as our
captioner forms them) and runs Hugging Face `generate` on them: SmolLM2 (or the run's
LM) loaded by transformers from the same GGUF file (dequantized to f32), batches of the
run's size in our order, left-padded with an attention mask, greedy, at most CAP new
tokens, stopping at the run's end token, with transformers' KV cache. Timed from the
first batch to the last (the model loaded and one batch decoded untimed first).

Usage: python narrate_peer.py GGUF INPUTS.safetensors BATCH CAP END THREADS → JSON
{seconds, tokens: [[id, ...], ...]} (each caption's ids, the end excluded)
"""
import json
import os
import sys
import time

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_VERBOSITY", "error")

import torch  # noqa: E402
from safetensors.torch import load_file  # noqa: E402
from transformers import AutoModelForCausalLM  # noqa: E402

gguf, inputs, batch, cap, end, threads = sys.argv[1:7]
batch, cap, end = int(batch), int(cap), int(end)
torch.set_num_threads(int(threads))
tensors = load_file(inputs)
events = [tensors[k] for k in sorted(tensors)]
folder, name = os.path.split(gguf)
model = AutoModelForCausalLM.from_pretrained(folder, gguf_file=name, torch_dtype=torch.float32)
model.eval()


def decode(chunk):
    longest = max(x.shape[0] for x in chunk)
    width = chunk[0].shape[1]
    x = torch.stack([torch.cat([x.new_zeros(longest - x.shape[0], width), x]) for x in chunk])
    mask = torch.tensor([[0] * (longest - x.shape[0]) + [1] * x.shape[0] for x in chunk])
    with torch.no_grad():
        out = model.generate(
            inputs_embeds=x,
            attention_mask=mask,
            max_new_tokens=cap,
            do_sample=False,
            eos_token_id=end,
            pad_token_id=end,
        )
    # With inputs_embeds and no input ids, generate returns the new tokens only.
    captions = []
    for row in out.tolist():
        captions.append(row[: row.index(end)] if end in row else row)
    return captions


decode(events[:batch])
t0 = time.perf_counter()
tokens = []
for i in range(0, len(events), batch):
    tokens += decode(events[i : i + batch])
json.dump({"seconds": time.perf_counter() - t0, "tokens": tokens}, sys.stdout)
