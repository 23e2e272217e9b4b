"""The PyTorch peer of `benches/closed_set.rs`: DeepConvLSTM and TinyHAR as their papers
and reference code build them (the same networks as `model/src/baselines/closed_set/`),
trained with the same rules — Adam 1e-3 with L2 weight decay 1e-4, batch 64, a shuffled
pass per epoch, cross-entropy, the epoch of best validation window Macro-F1 kept — on the
windows the Rust side wrote (normalized, labelled), and scored on the test windows.

Usage: python closed_set_peer.py WINDOWS.safetensors ARCH EPOCHS SEEDS THREADS STEPS
  → JSON {step_ms, runs: [{seed, best_epoch, test_accuracy, test_macro_f1}]}
SEEDS is a comma list; STEPS the timed training steps (after three warm-up steps).
"""
import json
import sys
import time

import torch
import torch.nn as nn
import torch.nn.functional as F
from safetensors.torch import load_file


class DeepConvLSTM(nn.Module):
    def __init__(self, channels, classes, filters=64, units=128, dropout=0.5):
        super().__init__()
        self.convs = nn.ModuleList(
            nn.Conv2d(1 if i == 0 else filters, filters, (5, 1)) for i in range(4)
        )
        self.lstm0 = nn.LSTM(channels * filters, units, batch_first=True)
        self.lstm1 = nn.LSTM(units, units, batch_first=True)
        self.fc = nn.Linear(units, classes)
        self.p = dropout

    def forward(self, x):
        h = x.unsqueeze(1)
        for c in self.convs:
            h = F.relu(c(h))
        b, f, l, c = h.shape
        seq = h.permute(0, 2, 1, 3).reshape(b, l, f * c)
        for lstm in (self.lstm0, self.lstm1):
            seq, _ = lstm(F.dropout(seq, self.p, self.training))
        return self.fc(F.dropout(seq[:, -1], self.p, self.training))


class TinyHAR(nn.Module):
    HEADS, HEAD_DIM, MLP = 4, 16, 16

    def __init__(self, channels, classes, filters=20, dropout=0.1):
        super().__init__()
        f = filters
        self.convs = nn.ModuleList(
            nn.Conv2d(1 if i == 0 else f, f, (5, 1), (2 if i % 2 == 1 else 1, 1)) for i in range(4)
        )
        self.bns = nn.ModuleList(nn.BatchNorm2d(f) for _ in range(4))
        inner = self.HEADS * self.HEAD_DIM
        self.norm_attn, self.norm_ff = nn.LayerNorm(f), nn.LayerNorm(f)
        self.qkv = nn.Linear(f, 3 * inner, bias=False)
        self.attn_out = nn.Linear(inner, f)
        self.ff0, self.ff1 = nn.Linear(f, self.MLP), nn.Linear(self.MLP, f)
        self.fusion = nn.Linear(channels * f, 2 * f)
        self.lstm = nn.LSTM(2 * f, 2 * f, batch_first=True)
        self.att_proj = nn.Linear(2 * f, 2 * f)
        self.att_score = nn.Linear(2 * f, 1, bias=False)
        self.gamma = nn.Parameter(torch.zeros(1))
        self.prediction = nn.Linear(2 * f, classes)
        self.p = dropout

    def attention(self, x):
        n, c, _ = x.shape
        q, k, v = self.qkv(x).chunk(3, -1)
        heads = lambda t: t.reshape(n, c, self.HEADS, self.HEAD_DIM).transpose(1, 2)
        q, k, v = heads(q), heads(k), heads(v)
        w = torch.softmax(q @ k.transpose(-1, -2) * self.HEAD_DIM**-0.5, -1)
        return self.attn_out((w @ v).transpose(1, 2).reshape(n, c, -1))

    def forward(self, x):
        h = x.unsqueeze(1)
        for conv, bn in zip(self.convs, self.bns):
            h = bn(F.relu(conv(h)))
        b, f, l, c = h.shape
        t = h.permute(0, 2, 3, 1).reshape(b * l, c, f)
        t = t + self.attention(self.norm_attn(t))
        t = t + self.ff1(F.gelu(self.ff0(self.norm_ff(t))))
        t = F.dropout(t.reshape(b, l, c * f), self.p, self.training)
        seq, _ = self.lstm(F.relu(self.fusion(t)))
        score = torch.softmax(self.att_score(torch.tanh(self.att_proj(seq))).squeeze(-1), -1)
        context = (score.unsqueeze(-1) * seq).sum(1)
        return self.prediction(seq[:, -1] + self.gamma * context)


def macro_f1(truth, pred):
    """Accuracy and Macro-F1 over the classes present in `truth` (zero division → 0)."""
    f1s = []
    for c in torch.unique(truth).tolist():
        tp = int(((pred == c) & (truth == c)).sum())
        p = tp / max(int((pred == c).sum()), 1)
        r = tp / max(int((truth == c).sum()), 1)
        f1s.append(0.0 if p + r == 0 else 2 * p * r / (p + r))
    return float((pred == truth).float().mean()), sum(f1s) / len(f1s)


def predict(net, x):
    net.eval()
    with torch.no_grad():
        out = torch.cat([net(x[i : i + 256]).argmax(-1) for i in range(0, len(x), 256)])
    net.train()
    return out


def main():
    path, arch, epochs, seeds, threads, steps = sys.argv[1:7]
    torch.set_num_threads(int(threads))
    d = load_file(path)
    classes = int(d["classes"].item())
    channels = d["train_x"].shape[2]
    build = {"deepconvlstm": DeepConvLSTM, "tinyhar": TinyHAR}[arch]
    runs, step_ms = [], None
    for seed in (int(s) for s in seeds.split(",")):
        if int(epochs) == 0 and step_ms is not None:
            break
        torch.manual_seed(seed)
        net = build(channels, classes)
        opt = torch.optim.Adam(net.parameters(), lr=1e-3, weight_decay=1e-4)
        x, y = d["train_x"], d["train_y"]

        def step(idx):
            loss = F.cross_entropy(net(x[idx]), y[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()

        if step_ms is None and int(steps) > 0:
            timing = build(channels, classes)
            timing.load_state_dict(net.state_dict())
            saved = (net, opt)
            net, opt = timing, torch.optim.Adam(timing.parameters(), lr=1e-3, weight_decay=1e-4)
            idx = torch.arange(min(64, len(x)))
            for _ in range(3):
                step(idx)
            t0 = time.perf_counter()
            for _ in range(int(steps)):
                step(idx)
            step_ms = (time.perf_counter() - t0) / int(steps) * 1e3
            net, opt = saved
        if int(epochs) == 0:
            continue
        best, best_epoch, state = -1.0, 0, None
        for epoch in range(1, int(epochs) + 1):
            for idx in torch.randperm(len(x)).split(64):
                step(idx)
            _, f1 = macro_f1(d["val_y"], predict(net, d["val_x"]))
            if f1 > best + 1e-9:
                best, best_epoch = f1, epoch
                state = {k: v.clone() for k, v in net.state_dict().items()}
        net.load_state_dict(state)
        acc, f1 = macro_f1(d["test_y"], predict(net, d["test_x"]))
        runs.append(
            {"seed": seed, "best_epoch": best_epoch, "test_accuracy": acc, "test_macro_f1": f1}
        )
    print(json.dumps({"step_ms": step_ms, "runs": runs}))


if __name__ == "__main__":
    main()
