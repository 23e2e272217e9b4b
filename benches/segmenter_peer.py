"""The PyTorch peer of `benches/segmenter.rs`: the same stage-2 segmenter (token + body +
time embeddings, 2 pre-norm encoder and 2 decoder layers with GELU feed-forwards, 16
queries, confidence / centre-duration / identity / class heads after every decoder
layer), the same set loss (Hungarian matching per window on values with scipy, weighted
BCE, ℓ1, 1 − GIoU, class cross-entropy at every layer, the contrastive identity term on
the last), Adam with L2 weight decay, on the same deterministic batch, timed the same way.

With REFINE 1 (the default architecture) the queries are anchored and refined layer by
layer: a learned reference (centre, duration) per query, positional embeddings of its sine
embedding added to attention queries and keys (never values), the chunks' sine embedding
on the cross-attention keys, one zero-initialised correction head per decoder layer.

Usage: python segmenter_peer.py STEPS THREADS [REFINE] → JSON {step_ms}
"""
import json
import math
import sys
import time

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
from scipy.optimize import linear_sum_assignment

B, P, N, K, D, H, FF, Q, E, CLS, TGT = 64, 15, 10, 128, 128, 4, 256, 16, 32, 24, 4
DROP = 0.1


class Attention(nn.Module):
    def __init__(self):
        super().__init__()
        self.q, self.k, self.v, self.out = (nn.Linear(D, D) for _ in range(4))

    def forward(self, x, mem, pad=None, val=None):
        val = mem if val is None else val
        b, lq, _ = x.shape
        lk = mem.shape[1]
        split = lambda t, l: t.view(b, l, H, D // H).transpose(1, 2)
        mask = None
        if pad is not None:
            take = ~pad
            none = ~take.any(-1, keepdim=True)
            mask = (take | none).view(b, 1, 1, lk)
        y = F.scaled_dot_product_attention(
            split(self.q(x), lq), split(self.k(mem), lk), split(self.v(val), lk), attn_mask=mask
        )
        return self.out(y.transpose(1, 2).reshape(b, lq, D))


class FeedForward(nn.Module):
    def __init__(self):
        super().__init__()
        self.up, self.down = nn.Linear(D, FF), nn.Linear(FF, D)

    def forward(self, x):
        return self.down(F.dropout(F.gelu(self.up(x)), DROP, self.training))


class Encoder(nn.Module):
    def __init__(self):
        super().__init__()
        self.n1, self.attn, self.n2, self.ffn = nn.LayerNorm(D), Attention(), nn.LayerNorm(D), FeedForward()

    def forward(self, x, pad):
        h = self.n1(x)
        x = x + F.dropout(self.attn(h, h, pad), DROP, self.training)
        return x + F.dropout(self.ffn(self.n2(x)), DROP, self.training)


class Decoder(nn.Module):
    def __init__(self):
        super().__init__()
        self.n1, self.sa, self.n2, self.ca = nn.LayerNorm(D), Attention(), nn.LayerNorm(D), Attention()
        self.n3, self.ffn = nn.LayerNorm(D), FeedForward()

    def forward(self, x, mem, pad, pos=None):
        h = self.n1(x)
        if pos is None:
            x = x + F.dropout(self.sa(h, h), DROP, self.training)
            x = x + F.dropout(self.ca(self.n2(x), mem, pad), DROP, self.training)
        else:
            qk = h + pos[0]
            x = x + F.dropout(self.sa(qk, qk, val=h), DROP, self.training)
            x = x + F.dropout(self.ca(self.n2(x) + pos[1], mem + pos[2], pad, val=mem), DROP, self.training)
        return x + F.dropout(self.ffn(self.n3(x)), DROP, self.training)


def sine(x, dim):
    freq = torch.exp(torch.arange(dim // 2, dtype=torch.float32) * (-2.0 * math.log(10000.0) / dim))
    phase = (x * 2 * math.pi).unsqueeze(-1) * freq
    return torch.cat([phase.sin(), phase.cos()], -1)


def logit(p):
    return math.log(p / (1 - p))


class Segmenter(nn.Module):
    def __init__(self, refine):
        super().__init__()
        self.refine = refine
        if refine:
            init = [[logit((i + 0.5) / Q), logit([0.1, 0.2, 0.4][i % 3])] for i in range(Q)]
            self.reference = nn.Parameter(torch.tensor(init))
            self.position = nn.Sequential(nn.Linear(D, D), nn.ReLU(), nn.Linear(D, D))
            self.heads = nn.ModuleList(nn.Sequential(nn.Linear(D, D), nn.ReLU(), nn.Linear(D, 2)) for _ in range(2))
            for head in self.heads:
                nn.init.zeros_(head[2].weight)
                nn.init.zeros_(head[2].bias)
        self.token, self.body, self.time = nn.Embedding(K + 1, D), nn.Embedding(15, D), nn.Embedding(N, D)
        self.enc = nn.ModuleList(Encoder() for _ in range(2))
        self.queries = nn.Parameter(torch.randn(Q, D))
        self.dec = nn.ModuleList(Decoder() for _ in range(2))
        self.norm = nn.LayerNorm(D)
        self.conf = nn.Linear(D, 1)
        self.span = nn.Sequential(nn.Linear(D, D), nn.ReLU(), nn.Linear(D, 2))
        self.ident, self.cls = nn.Linear(D, E), nn.Linear(D, CLS)

    def forward(self, tokens, body, pad):
        b = tokens.shape[0]
        x = self.token(tokens) + self.body(body).unsqueeze(2) + self.time(torch.arange(N)).view(1, 1, N, D)
        padf = pad.view(b, P * N)
        mem = F.dropout(x.view(b, P * N, D), DROP, self.training)
        for layer in self.enc:
            mem = layer(mem, padf)
        q = self.queries.unsqueeze(0).expand(b, Q, D)
        out = []
        if self.refine:
            mpos = sine((torch.arange(N) + 0.5) / N, D).view(1, 1, N, D).expand(1, P, N, D).reshape(1, P * N, D)
            ref = self.reference.unsqueeze(0).expand(b, Q, 2)
        for li, layer in enumerate(self.dec):
            if self.refine:
                at = ref.sigmoid()
                both = torch.cat([sine(at[..., 0], D // 2), sine(at[..., 1], D // 2)], -1)
                q = layer(q, mem, padf, (self.position(both), sine(at[..., 0], D), mpos))
                h = self.norm(q)
                logits = ref + self.heads[li](h)
                span = logits.sigmoid()
                ref = logits.detach()
            else:
                q = layer(q, mem, padf)
                h = self.norm(q)
                span = self.span(h).sigmoid()
            out.append((self.conf(h).squeeze(-1), span[..., 0], span[..., 1], F.normalize(self.ident(h), dim=-1, eps=1e-6), self.cls(h)))
        return out


def batch():
    b, p, n = np.meshgrid(np.arange(B), np.arange(P), np.arange(N), indexing="ij")
    tokens = torch.tensor((b * 31 + p * 7 + n * 3) % K)
    body = torch.tensor(np.tile(np.arange(P), (B, 1)))
    pad = torch.zeros(B, P, N, dtype=torch.bool)
    targets = []
    for w in range(B):
        t = []
        for k in range(TGT):
            s = ((w * 7 + k * 13) % 17) / 20.0
            t.append((s, min(1.0, s + 0.1 + ((w + k) % 5) * 0.05), (w + k) % (CLS - 1), k))
        targets.append(t)
    return tokens, body, pad, targets


def giou(sh, eh, s, e):
    inter = (torch.minimum(eh, e) - torch.maximum(sh, s)).clamp_min(0)
    union = (eh - sh) + (e - s) - inter
    hull = torch.maximum(eh, e) - torch.minimum(sh, s)
    return inter / union.clamp_min(1e-6) - (hull - union) / hull.clamp_min(1e-6)


def set_loss(layers, targets):
    n_t = sum(len(t) for t in targets)
    total = 0.0
    for li, (logit, c, d, ident, cls) in enumerate(layers):
        with torch.no_grad():
            p = logit.sigmoid().numpy()
            s = (c - d / 2).clamp_min(0).numpy()
            e = (c + d / 2).clamp_max(1).numpy()
            lp = cls.log_softmax(-1).numpy()
        matched = []
        for w, t in enumerate(targets):
            ts = np.array([x[0] for x in t]); te = np.array([x[1] for x in t]); tc = [x[2] for x in t]
            inter = np.clip(np.minimum(e[w][:, None], te) - np.maximum(s[w][:, None], ts), 0, None)
            union = (e[w] - s[w])[:, None] + (te - ts) - inter
            tiou = np.where(union > 0, inter / np.maximum(union, 1e-12), 0)
            cost = (-np.log(np.maximum(p[w], 1e-6)))[:, None] + 5 * (np.abs(s[w][:, None] - ts) + np.abs(e[w][:, None] - te)) + 2 * (1 - tiou) - lp[w][:, tc]
            rows, cols = linear_sum_assignment(cost)
            matched += [(w, q, k) for q, k in zip(rows, cols)]
        labels = torch.zeros_like(logit)
        bi = torch.tensor([m[0] for m in matched]); qi = torch.tensor([m[1] for m in matched])
        labels[bi, qi] = 1.0
        conf = F.binary_cross_entropy_with_logits(logit, labels, weight=labels * 0.9 + 0.1, reduction="sum") / n_t
        sh, eh = (c - d / 2)[bi, qi], (c + d / 2)[bi, qi]
        ts = torch.tensor([targets[w][k][0] for w, _, k in matched]); te = torch.tensor([targets[w][k][1] for w, _, k in matched])
        tc = torch.tensor([targets[w][k][2] for w, _, k in matched])
        l1 = ((sh - ts).abs() + (eh - te).abs()).sum() / n_t
        g = (1 - giou(sh, eh, ts, te)).sum() / n_t
        ce = F.cross_entropy(cls[bi, qi], tc, reduction="sum") / n_t
        total = total + conf + 5 * l1 + 2 * g + ce
        if li == len(layers) - 1:
            v = ident[bi, qi]
            sim = v @ v.T
            sess = torch.tensor([w // 4 for w, _, _ in matched])
            event = torch.tensor([targets[w][k][3] for w, _, k in matched])
            same = (sess[:, None] == sess[None, :]) & (event[:, None] == event[None, :])
            pos = (same & (bi[:, None] != bi[None, :])).float()
            neg = (~same).float()
            total = total + ((1 - sim) * pos).sum() / pos.sum() + ((sim - 0.2).clamp_min(0) * neg).sum() / neg.sum()
    return total


def main():
    steps, threads = int(sys.argv[1]), int(sys.argv[2])
    refine = len(sys.argv) > 3 and sys.argv[3] == "1"
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    model = Segmenter(refine)
    model.train()
    opt = torch.optim.Adam(model.parameters(), lr=1e-3, weight_decay=1e-4)
    tokens, body, pad, targets = batch()

    def step():
        loss = set_loss(model(tokens, body, pad), targets)
        opt.zero_grad()
        loss.backward()
        opt.step()

    for _ in range(3):
        step()
    t0 = time.perf_counter()
    for _ in range(steps):
        step()
    print(json.dumps({"step_ms": (time.perf_counter() - t0) / steps * 1e3}))


main()
