"""The transformers peer of `benches/lm_decode.rs`: greedy decoding of the same prompt ids
by the same GGUF file (transformers dequantizes it to f32), one batch size after another,
left-padded with an attention mask, exactly NEW tokens per prompt (no end token), timed
like the Rust side (one untimed warm-up batch, then every prompt).

Usage: python lm_decode_peer.py GGUF IDS_JSON NEW THREADS BATCHES → JSON
{rows: [{batch, ms (per prompt), tokens: [[id, ...], ...]}]}
"""
import json
import os
import sys
import time

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_VERBOSITY", "error")

import torch  # noqa: E402
from transformers import AutoModelForCausalLM  # noqa: E402

gguf, ids, new, threads, batches = sys.argv[1:6]
prompts = json.loads(ids)
new, threads = int(new), int(threads)
torch.set_num_threads(threads)
folder, name = os.path.split(gguf)
model = AutoModelForCausalLM.from_pretrained(folder, gguf_file=name, torch_dtype=torch.float32)
model.eval()


def decode(chunk):
    longest = max(len(p) for p in chunk)
    ids = torch.tensor([[0] * (longest - len(p)) + p for p in chunk])
    mask = torch.tensor([[0] * (longest - len(p)) + [1] * len(p) for p in chunk])
    with torch.no_grad():
        out = model.generate(
            input_ids=ids,
            attention_mask=mask,
            max_new_tokens=new,
            min_new_tokens=new,
            do_sample=False,
            eos_token_id=None,
            pad_token_id=0,
        )
    return out[:, longest:].tolist()


rows = []
for batch in (int(b) for b in batches.split(",")):
    decode(prompts[:batch])
    t0 = time.perf_counter()
    tokens = []
    for i in range(0, len(prompts), batch):
        tokens += decode(prompts[i : i + batch])
    ms = (time.perf_counter() - t0) * 1e3 / len(prompts)
    rows.append({"batch": batch, "ms": ms, "tokens": tokens})
json.dump({"rows": rows}, sys.stdout)
