"""The PyTorch peer of `benches/narrator_step.rs`: the same stage-3 training step — the
Q-Former (token + body + time embeddings, 16 learned queries, 2 pre-norm decoder layers
of width 256 with self-attention, cross-attention to the sensor tokens and a GELU
feed-forward, LayerNorm, one linear bridge to the LM's width) into SmolLM2-135M loaded by
transformers from the same GGUF file (f32, frozen), the sequences laid out as the Rust side
lays them out (prompt start, semantic tokens, header, caption; right-padded), only the
caption positions projected onto the vocabulary, cross-entropy, backward, Adam with L2
weight decay — on the batch the Rust side describes, timed the same way (three untimed
steps, then STEPS). Every event's whole sequence goes through the LM: the plain PyTorch
way, with no shared-start cache.

Usage: python narrator_step_peer.py GGUF SPEC_JSON STEPS THREADS → JSON
{rows: [{layout, step_ms}]}
"""
import json
import os
import sys
import time

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_VERBOSITY", "error")

import torch  # noqa: E402
import torch.nn as nn  # noqa: E402
import torch.nn.functional as F  # noqa: E402
from transformers import AutoModelForCausalLM  # noqa: E402

D, H, FF, Q, LAYERS, DROP = 256, 4, 512, 16, 2, 0.1

gguf, spec, steps, threads = sys.argv[1:5]
spec, steps = json.loads(spec), int(steps)
torch.set_num_threads(int(threads))
torch.manual_seed(0)
P, N, K = spec["P"], spec["N"], spec["K"]
B = len(spec["tokens"])
tokens = torch.tensor(spec["tokens"]).view(B, P, N)
padding = tokens.eq(K)
body = torch.arange(P).unsqueeze(0).repeat(B, 1)

folder, name = os.path.split(gguf)
lm = AutoModelForCausalLM.from_pretrained(folder, gguf_file=name, torch_dtype=torch.float32)
lm.eval()
lm.requires_grad_(False)
embed = lm.get_input_embeddings()
WIDTH = embed.weight.shape[1]


class Layer(nn.Module):
    def __init__(self):
        super().__init__()
        self.norm1, self.norm2, self.norm3 = (nn.LayerNorm(D) for _ in range(3))
        self.self_attn = nn.MultiheadAttention(D, H, dropout=DROP, batch_first=True)
        self.cross_attn = nn.MultiheadAttention(D, H, dropout=DROP, batch_first=True)
        self.ffn = nn.Sequential(nn.Linear(D, FF), nn.GELU(), nn.Dropout(DROP), nn.Linear(FF, D))
        self.drop = nn.Dropout(DROP)

    def forward(self, x, memory, pad):
        h = self.norm1(x)
        x = x + self.drop(self.self_attn(h, h, h, need_weights=False)[0])
        h = self.norm2(x)
        x = x + self.drop(
            self.cross_attn(h, memory, memory, key_padding_mask=pad, need_weights=False)[0]
        )
        return x + self.drop(self.ffn(self.norm3(x)))


class QFormer(nn.Module):
    def __init__(self):
        super().__init__()
        self.token, self.body, self.time = nn.Embedding(K + 1, D), nn.Embedding(P, D), nn.Embedding(N, D)
        self.queries = nn.Parameter(torch.randn(Q, D))
        self.layers = nn.ModuleList(Layer() for _ in range(LAYERS))
        self.norm, self.bridge = nn.LayerNorm(D), nn.Linear(D, WIDTH)
        self.drop = nn.Dropout(DROP)

    def forward(self):
        x = self.token(tokens) + self.body(body).unsqueeze(2) + self.time(torch.arange(N)).view(1, 1, N, D)
        x = self.drop(x.view(B, P * N, D))
        q = self.queries.unsqueeze(0).expand(B, Q, D)
        for layer in self.layers:
            q = layer(q, x, padding.view(B, P * N))
        return self.bridge(self.norm(q))


def ids(xs):
    return embed(torch.tensor(xs, dtype=torch.long))


def step_fn(events):
    qformer = QFormer()
    qformer.train()
    opt = torch.optim.Adam(qformer.parameters(), lr=1e-3, weight_decay=1e-4)

    def step():
        opt.zero_grad()
        z = qformer()
        seqs, at, targets = [], [], []
        for i, e in enumerate(events):
            x = torch.cat([ids(e["before"]), z[i], ids(e["after"]), ids(e["caption"][:-1])])
            context = len(e["before"]) + Q + len(e["after"])
            at += [(i, context - 1 + k) for k in range(len(e["caption"]))]
            targets += e["caption"]
            seqs.append(x)
        t_max = max(s.shape[0] for s in seqs)
        x = torch.stack([F.pad(s, (0, 0, 0, t_max - s.shape[0])) for s in seqs])
        hidden = lm.model(inputs_embeds=x).last_hidden_state.reshape(-1, WIDTH)
        rows = hidden[torch.tensor([b * t_max + t for b, t in at])]
        loss = F.cross_entropy(lm.lm_head(rows), torch.tensor(targets))
        loss.backward()
        opt.step()

    return step


rows = []
for layout in spec["layouts"]:
    step = step_fn(layout["events"])
    for _ in range(3):
        step()
    t0 = time.perf_counter()
    for _ in range(steps):
        step()
    rows.append({"layout": layout["layout"], "step_ms": (time.perf_counter() - t0) / steps * 1e3})
json.dump({"rows": rows}, sys.stdout)
