"""The PyTorch peer of `benches/tokenizer.rs`: the same Spectral VQ-VAE (layers, views,
losses, Adam with L2 weight decay) on the same batch shape, timed the same way.

Usage: python tokenizer_peer.py VARIANT STEPS THREADS   → prints JSON {step_ms, encode_chunks_per_s}
"""
import json
import math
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


def main():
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
