"""Reference logits for the Rust llama forward: Hugging Face transformers loading the same
GGUF file (`gguf_file=`; it dequantizes the weights and undoes llama.cpp's Q/K permutation).

stdin: {"gguf": PATH, "prompt": TEXT, "positions": [i, ...]}
stdout: {"ids": [...], "logits": {"i": [vocab floats]}, "greedy": [ids of 12 greedy tokens]}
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
model = AutoModelForCausalLM.from_pretrained(folder, gguf_file=name, torch_dtype=torch.float32)
model.eval()
ids = tok(req["prompt"], add_special_tokens=False)["input_ids"]
with torch.no_grad():
    logits = model(torch.tensor([ids])).logits[0]
    greedy = model.generate(torch.tensor([ids]), max_new_tokens=12, do_sample=False)[0][len(ids):]
out = {
    "ids": ids,
    "logits": {str(i): logits[i].tolist() for i in req["positions"]},
    "greedy": greedy.tolist(),
}
json.dump(out, sys.stdout)
