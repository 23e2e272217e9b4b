"""torch.optim.Adam on a fixed problem, for tests/adam_reference.rs.

stdin: {"p0": [...], "coefs": [[...] per step], "lr", "weight_decay"}
loss at step t is sum(p * coefs[t]) + 0.5 * sum(p**2), so the gradient is coefs[t] + p.
stdout: {"p": [...]} after all steps.
"""
import json
import sys

import torch

req = json.load(sys.stdin)
p = torch.tensor(req["p0"], dtype=torch.float32, requires_grad=True)
opt = torch.optim.Adam([p], lr=req["lr"], weight_decay=req["weight_decay"])
for c in req["coefs"]:
    opt.zero_grad()
    loss = (p * torch.tensor(c, dtype=torch.float32)).sum() + 0.5 * (p * p).sum()
    loss.backward()
    opt.step()
json.dump({"p": p.detach().tolist()}, sys.stdout)
