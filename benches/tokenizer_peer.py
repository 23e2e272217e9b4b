"""The PyTorch peer of `benches/tokenizer.rs`: the same Spectral VQ-VAE (layers, views,
losses, Adam with L2 weight decay) on the same batch shape, timed the same way.

Usage:
  python tokenizer_peer.py VARIANT STEPS THREADS      → JSON {step_ms, encode_chunks_per_s}
  python tokenizer_peer.py e2e SHARDS VARIANT THREADS → JSON {load_s, train_s, chunks}

`e2e` is the job `narrated train tokenizer --split none --epochs 1` does, the usual
PyTorch way: pyarrow reads the export's imu table, numpy cuts every position of every
session into 2 s chunks (a chunk with an invalid or missing sample left out, a channel
group a sensor lacks zeroed and flagged), ⌈15 %⌉ of the sessions validate, z-scores come
from the training chunks; then k-means++ and 20 Lloyd iterations on 4096 latents, one
shuffled epoch of batches of 64 with a dead-code restart every 100 batches, and the
validation losses.
"""
import json
import math
import pathlib
import sys
import time

import torch
import torch.nn as nn
import torch.nn.functional as F

C, L, B, K, D, E, W = 9, 60, 64, 128, 64, 128, 32
N_FFT, HOP, S, OMEGA0 = 16, 4, 16, 6.0


def cwt_matrices(length):
    lo, hi = 2.0, max(length / 2.0, 2.5)
    scales = [lo * (hi / lo) ** (i / (S - 1)) for i in range(S)]
    t = torch.arange(length, dtype=torch.float64)
    d = t[None, :] - t[:, None]  # [b, t] = t - b
    re, im = [], []
    for a in scales:
        u = d / a
        env = math.pi ** -0.25 * torch.exp(-0.5 * u * u) / math.sqrt(a)
        re.append(env * torch.cos(OMEGA0 * u))
        im.append(-env * torch.sin(OMEGA0 * u))
    return torch.cat(re).float(), torch.cat(im).float()  # [S*L, L]


class Views:
    def __init__(self):
        self.window = torch.hann_window(N_FFT, periodic=True)
        self.re, self.im = cwt_matrices(L)

    def stft(self, x):
        b, c, l = x.shape
        flat = F.pad(x.reshape(b * c, 1, l), (N_FFT // 2, N_FFT // 2), mode="reflect").squeeze(1)
        spec = torch.stft(flat, N_FFT, HOP, N_FFT, self.window, center=False, return_complex=True).abs()
        return spec.reshape(b, c, spec.shape[1], spec.shape[2])

    def cwt(self, x):
        b, c, l = x.shape
        flat = x.reshape(b * c, l)
        re, im = flat @ self.re.T, flat @ self.im.T
        return (re.square() + im.square() + 1e-12).sqrt().reshape(b, c, S, l)


def enc1d(length):
    l4 = length // 2 // 2
    return nn.Sequential(
        nn.Conv1d(C, W, 5, padding=2), nn.GELU(),
        nn.Conv1d(W, 2 * W, 4, stride=2, padding=1), nn.GELU(),
        nn.Conv1d(2 * W, 2 * W, 4, stride=2, padding=1), nn.GELU(),
        nn.Flatten(), nn.Linear(2 * W * l4, E))


def enc2d(f, t):
    h = lambda n: (n + 1) // 2
    return nn.Sequential(
        nn.Conv2d(C, W, 3, stride=2, padding=1), nn.GELU(),
        nn.Conv2d(W, 2 * W, 3, stride=2, padding=1), nn.GELU(),
        nn.Conv2d(2 * W, 2 * W, 3, stride=2, padding=1), nn.GELU(),
        nn.Flatten(), nn.Linear(2 * W * h(h(h(f))) * h(h(h(t))), E))


class Model(nn.Module):
    def __init__(self, variant):
        super().__init__()
        self.views = Views()
        self.use = {"raw": (1, 0, 0), "stft": (0, 1, 0), "wavelet": (0, 0, 1), "spectral": (1, 1, 1)}[variant]
        self.time = enc1d(L) if self.use[0] else None
        self.stft = enc2d(N_FFT // 2 + 1, 1 + L // HOP) if self.use[1] else None
        self.cwt = enc2d(S, L) if self.use[2] else None
        self.fuse = nn.Linear(sum(self.use) * E + 3, D)
        self.codebook = nn.Parameter(torch.empty(K, D).uniform_(-1 / K, 1 / K))
        l4 = (L + 3) // 4
        self.l4 = l4
        self.dec_in = nn.Linear(D, 2 * W * l4)
        self.up = nn.Sequential(
            nn.ConvTranspose1d(2 * W, 2 * W, 4, stride=2, padding=1), nn.GELU(),
            nn.ConvTranspose1d(2 * W, W, 4, stride=2, padding=1), nn.GELU(),
            nn.Conv1d(W, C, 5, padding=2))
        self.w_stft = 1.0 if self.use[1] else 0.0
        self.w_cwt = 1.0 if self.use[2] else 0.0

    def encode(self, x, g):
        parts = []
        if self.time is not None:
            parts.append(self.time(x))
        if self.stft is not None:
            parts.append(self.stft(torch.log1p(self.views.stft(x))))
        if self.cwt is not None:
            parts.append(self.cwt(torch.log1p(self.views.cwt(x))))
        parts.append(g)
        return F.normalize(self.fuse(torch.cat(parts, 1)), dim=-1, eps=1e-6)

    def forward(self, x, g):
        mask = g.repeat_interleave(3, 1)
        r = self.encode(x, g)
        codes_n = F.normalize(self.codebook, dim=-1, eps=1e-6)
        z = (r.detach() @ codes_n.T).argmax(1)
        q = codes_n[z]
        codebook = (r.detach() - q).square().mean()
        commit = 0.25 * (r - q.detach()).square().mean()
        q_st = r + (q - r).detach()
        h = F.gelu(self.dec_in(q_st)).reshape(x.shape[0], 2 * W, self.l4)
        x_hat = self.up(h)[:, :, :L]

        def l1(a, b):
            m = mask.reshape(mask.shape + (1,) * (a.dim() - 2))
            per = math.prod(a.shape[2:])
            return ((a - b).abs() * m).sum() / (m.sum() * per).clamp_min(1.0)

        def spectral(view, trained):
            with torch.no_grad():
                target = view(x)
            if trained:
                return l1(target, view(x_hat))
            with torch.no_grad():  # reported, not trained on
                return l1(target, view(x_hat))

        time_l = l1(x, x_hat)
        stft_l = spectral(self.views.stft, self.w_stft > 0)
        cwt_l = spectral(self.views.cwt, self.w_cwt > 0)
        total = time_l + self.w_stft * stft_l + self.w_cwt * cwt_l + codebook + commit
        return total, z


GROUPS = ["acc", "free_acc", "gyr"]


def load_chunks(shards):
    """(x [n, 9, L] float32, groups [n, 3] float32, session per chunk) from an export."""
    import numpy as np
    import pyarrow as pa
    import pyarrow.ipc as ipc

    index = json.loads((shards / "index.json").read_text())
    imu = pa.concat_tables(
        ipc.open_file(shards / s["tables"]["imu"]["file"]).read_all() for s in index["shards"]
    )
    sessions = imu.column("session").to_numpy(zero_copy_only=False)
    bounds = np.flatnonzero(sessions[1:] != sessions[:-1]) + 1
    starts, ends = np.r_[0, bounds], np.r_[bounds, len(sessions)]
    positions = sorted({c.split(".")[0] for c in imu.column_names if c.endswith(".valid")})
    xs, gs, who = [], [], []
    for p in positions:
        valid = imu.column(f"{p}.valid").to_numpy(zero_copy_only=False)
        chans = []
        for g in GROUPS:
            for a in "xyz":
                col = imu.column(f"{p}.{g}_{a}")
                chans.append((col.is_null().to_numpy(zero_copy_only=False),
                              col.fill_null(0.0).to_numpy(zero_copy_only=False)))
        for a, b in zip(starts, ends):
            if not valid[a:b].any():
                continue
            k = (b - a) // L
            if k == 0:
                continue
            present = np.array([any((~chans[3 * g + i][0][a:b]).any() for i in range(3)) for g in range(3)])
            ok = valid[a:a + k * L].reshape(k, L).all(1)
            x = np.zeros((k, C, L), dtype=np.float32)
            for c, (null, vals) in enumerate(chans):
                if present[c // 3]:
                    v = vals[a:a + k * L].reshape(k, L)
                    ok &= ~null[a:a + k * L].reshape(k, L).any(1) & np.isfinite(v).all(1)
                    x[:, c] = v
            xs.append(x[ok])
            gs.append(np.repeat(present[None].astype(np.float32), ok.sum(), 0))
            who.extend([sessions[a]] * int(ok.sum()))
    return np.concatenate(xs), np.concatenate(gs), np.array(who)


def kmeans_init(model, x, g, iters=20, sample=4096):
    with torch.no_grad():
        idx = torch.randperm(x.shape[0])[:sample]
        z = torch.cat([model.encode(x[b], g[b]) for b in idx.split(512)])
        centers = [z[torch.randint(len(z), (1,))]]
        d = (z - centers[0]).square().sum(1)
        for _ in range(K - 1):  # k-means++
            c = z[torch.multinomial(d + 1e-12, 1)]
            centers.append(c)
            d = torch.minimum(d, (z - c).square().sum(1))
        c = torch.cat(centers)
        for _ in range(iters):  # Lloyd on the sphere
            assign = (z @ c.T).argmax(1)
            s = torch.zeros_like(c).index_add_(0, assign, z)
            c = torch.where(s.norm(dim=1, keepdim=True) > 0, F.normalize(s, dim=1), c)
        model.codebook.copy_(c)


def end_to_end(shards, variant, threads):
    import numpy as np

    torch.set_num_threads(threads)
    torch.manual_seed(0)
    t0 = time.perf_counter()
    x, g, who = load_chunks(pathlib.Path(shards))
    ids = sorted(set(who))
    val_ids = set(ids[: max(1, math.ceil(0.15 * len(ids)))])
    val = np.isin(who, list(val_ids))
    xt, gt = x[~val], g[~val]
    mask = np.repeat(gt, 3, 1)[:, :, None].astype(bool)
    n = np.maximum(mask.sum(0), 1) * L
    mean = np.where(mask, xt, 0).sum((0, 2), keepdims=True) / n
    std = np.sqrt(np.where(mask, (xt - mean) ** 2, 0).sum((0, 2), keepdims=True) / n) + 1e-6
    norm = lambda a, gg: torch.from_numpy(np.where(np.repeat(gg, 3, 1)[:, :, None] > 0, (a - mean) / std, 0).astype(np.float32))
    tx, tg = norm(xt, gt), torch.from_numpy(gt)
    vx, vg = norm(x[val], g[val]), torch.from_numpy(g[val])
    load_s = time.perf_counter() - t0

    t0 = time.perf_counter()
    model = Model(variant)
    opt = torch.optim.Adam(model.parameters(), lr=1e-3, weight_decay=1e-4)
    kmeans_init(model, tx, tg)
    order = torch.randperm(tx.shape[0])
    usage = torch.zeros(K, dtype=torch.long)
    for i, b in enumerate(order.split(B)):
        loss, z = model(tx[b], tg[b])
        opt.zero_grad()
        loss.backward()
        opt.step()
        usage += torch.bincount(z, minlength=K)
        if (i + 1) % 100 == 0:  # dead-code restart from this batch's latents
            with torch.no_grad():
                dead = (usage == 0).nonzero().flatten()
                if len(dead):
                    r = model.encode(tx[b], tg[b])
                    model.codebook[dead] = r[torch.randint(len(r), (len(dead),))]
            usage.zero_()
    with torch.no_grad():
        val_loss = sum(model(vx[b], vg[b])[0].item() * len(b) for b in torch.arange(len(vx)).split(512))
    train_s = time.perf_counter() - t0
    print(json.dumps({"load_s": load_s, "train_s": train_s, "chunks": [len(tx), len(vx)], "val_loss": val_loss / max(len(vx), 1)}))


def main():
    if sys.argv[1] == "e2e":
        return end_to_end(sys.argv[2], sys.argv[3], int(sys.argv[4]))
    variant, steps, threads = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    model = Model(variant)
    opt = torch.optim.Adam(model.parameters(), lr=1e-3, weight_decay=1e-4)
    x = torch.randn(B, C, L).cumsum(2) / 3.0
    g = torch.ones(B, 3)
    for _ in range(3):  # warm-up
        loss, _ = model(x, g)
        opt.zero_grad()
        loss.backward()
        opt.step()
    t0 = time.perf_counter()
    for _ in range(steps):
        loss, _ = model(x, g)
        opt.zero_grad()
        loss.backward()
        opt.step()
    step_ms = (time.perf_counter() - t0) / steps * 1e3
    xb, gb = torch.randn(512, C, L), torch.ones(512, 3)
    with torch.no_grad():
        model.encode(xb, gb)
        t0 = time.perf_counter()
        reps = 10
        for _ in range(reps):
            r = model.encode(xb, gb)
            (r @ F.normalize(model.codebook, dim=-1).T).argmax(1)
        enc = 512 * reps / (time.perf_counter() - t0)
    print(json.dumps({"step_ms": step_ms, "encode_chunks_per_s": enc}))


if __name__ == "__main__":
    main()
