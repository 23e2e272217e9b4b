"""Reference logits for the Rust decoder forward: Hugging Face transformers loading the same
GGUF file (`gguf_file=`; it dequantizes the weights, undoes llama.cpp's Q/K permutation of
llama files and the `1 + w` of Gemma's norms, and builds the tokenizer from the metadata).

stdin: {"gguf": PATH, "prompt": TEXT, "positions": [i, ...],
        "texts": [TEXT, ...] (optional), "stop": true (optional; false: greedy ignores EOS),
        "more": [{"prompt": TEXT, "positions": [i, ...]}, ...] (optional: logits only)}
stdout: {"ids": [...], "logits": {"i": [vocab floats]}, "greedy": [ids of 12 greedy tokens],
         "text_ids": [[...] per text], "more": [{"ids": [...], "logits": {...}}, ...]}
"""
import json
import os
import sys

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_VERBOSITY", "error")

import torch  # noqa: E402
from transformers import AutoModelForCausalLM, AutoTokenizer  # noqa: E402

req = json.load(sys.stdin)
folder, name = os.path.split(req["gguf"])
torch.set_num_threads(2)
tok = AutoTokenizer.from_pretrained(folder, gguf_file=name)
model = AutoModelForCausalLM.from_pretrained(folder, gguf_file=name, dtype=torch.float32)
model.eval()
if not req.get("stop", True):
    model.generation_config.eos_token_id = None


def logits_at(prompt, positions):
    ids = tok(prompt, add_special_tokens=False)["input_ids"]
    with torch.no_grad():
        logits = model(torch.tensor([ids])).logits[0]
    return ids, {str(i): logits[i].tolist() for i in positions}


ids, logits = logits_at(req["prompt"], req["positions"])
more = [dict(zip(("ids", "logits"), logits_at(m["prompt"], m["positions"]))) for m in req.get("more", [])]
with torch.no_grad():
    greedy = model.generate(torch.tensor([ids]), max_new_tokens=12, do_sample=False)[0][len(ids):]
out = {
    "ids": ids,
    "logits": logits,
    "greedy": greedy.tolist(),
    "text_ids": [tok(t, add_special_tokens=False)["input_ids"] for t in req.get("texts", [])],
    "more": more,
}
json.dump(out, sys.stdout)
