"""Reference outputs of the official PyTorch stack for tests/text_reference.rs.

stdin: {"model": DIR, "layer": L, "sentences": [...], "cands": [...], "refs": [[...], ...]}
stdout: {"ids": [[...]], "hidden": [[...flattened layer-L vectors...]],
         "st": [[...sentence-transformers embeddings...]],
         "bertscore": {"P": [...], "R": [...], "F": [...]}, "bertscore_idf": {...}}
"""
import json
import os
import sys

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_VERBOSITY", "error")

import torch  # noqa: E402
from bert_score import score  # noqa: E402
from sentence_transformers import SentenceTransformer  # noqa: E402
from transformers import AutoModel, AutoTokenizer  # noqa: E402

torch.set_num_threads(2)


def main():
    req = json.load(sys.stdin)
    model_dir, layer = req["model"], req["layer"]
    tok = AutoTokenizer.from_pretrained(model_dir)
    model = AutoModel.from_pretrained(model_dir).eval()
    ids, hidden = [], []
    for s in req["sentences"]:
        enc = tok(s, return_tensors="pt")
        with torch.no_grad():
            out = model(**enc, output_hidden_states=True)
        ids.append(enc["input_ids"][0].tolist())
        hidden.append(out.hidden_states[layer][0].flatten().tolist())
    st = SentenceTransformer(model_dir, device="cpu")
    emb = st.encode(req["sentences"], convert_to_numpy=True, normalize_embeddings=False).tolist()
    result = {"ids": ids, "hidden": hidden, "st": emb}
    for key, idf in (("bertscore", False), ("bertscore_idf", True)):
        p, r, f = score(req["cands"], req["refs"], model_type=model_dir, num_layers=layer, idf=idf, batch_size=8, lang="en")
        result[key] = {"P": p.tolist(), "R": r.tolist(), "F": f.tolist()}
    json.dump(result, sys.stdout)


if __name__ == "__main__":
    main()
