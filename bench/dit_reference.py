"""The dit-small DiT of tandem (src/policy/networks.cpp) written in Debian's python3-torch, eager
mode, for a side-by-side speed comparison. Usage: /usr/bin/python3 bench/dit_reference.py
Prints chunk latency (10 DDIM steps) at M = 1 and M = 16 and the training step time at batch 64."""
import math
import time

import torch
import torch.nn as nn
import torch.nn.functional as F

E, HEADS, ENC, DEC, RATIO, STATE, H, T, A = 64, 4, 1, 3, 4, 22, 2, 16, 8


class Attention(nn.Module):
    def __init__(self):
        super().__init__()
        self.q, self.k, self.v, self.out = (nn.Linear(E, E) for _ in range(4))

    def forward(self, x, mem):
        b, l, _ = x.shape
        s = mem.shape[1]
        d = E // HEADS
        q = self.q(x).view(b, l, HEADS, d).transpose(1, 2)
        k = self.k(mem).view(b, s, HEADS, d).transpose(1, 2)
        v = self.v(mem).view(b, s, HEADS, d).transpose(1, 2)
        w = torch.softmax(q @ k.transpose(-2, -1) / math.sqrt(d), -1)
        return self.out((w @ v).transpose(1, 2).reshape(b, l, E))


def ff():
    return nn.Sequential(nn.Linear(E, E * RATIO), nn.GELU(), nn.Linear(E * RATIO, E))


def sincos(t, width, lo, hi):
    frac = torch.linspace(0, 1, width // 2)
    period = lo * (hi / lo) ** frac
    ang = t.float()[:, None] / period[None] * 2 * math.pi
    return torch.cat([torch.sin(ang), torch.cos(ang)], 1)


class DiT(nn.Module):
    def __init__(self):
        super().__init__()
        self.state_mlp = nn.Sequential(nn.Linear(STATE, E), nn.SiLU(), nn.Linear(E, E))
        self.position = nn.Parameter(torch.randn(1, H, E) * 0.02)
        self.enc = nn.ModuleList([nn.ModuleList([nn.LayerNorm(E), Attention(), nn.LayerNorm(E), ff()]) for _ in range(ENC)])
        self.enc_norm = nn.LayerNorm(E)
        self.action_in = nn.Linear(A, E)
        self.time_mlp = nn.Sequential(nn.Linear(E, E), nn.SiLU(), nn.Linear(E, E))
        self.action_position = nn.Parameter(torch.randn(1, T, E) * 0.02)
        self.blocks = nn.ModuleList([nn.ModuleList([nn.LayerNorm(E, elementwise_affine=False), Attention(),
                                                    nn.LayerNorm(E, elementwise_affine=False), ff(),
                                                    nn.Linear(E, 6 * E)]) for _ in range(DEC)])
        self.final_norm = nn.LayerNorm(E, elementwise_affine=False)
        self.final_mod = nn.Linear(E, 2 * E)
        self.action_out = nn.Linear(E, A)

    def encode(self, states):
        x = self.state_mlp(states) + self.position
        for n1, att, n2, mlp in self.enc:
            n = n1(x)
            x = x + att(n, n)
            x = x + mlp(n2(x))
        return self.enc_norm(x)

    def forward(self, x, t, mem):
        b = x.shape[0]
        mem = mem.expand(b, -1, -1)
        c = F.silu(mem.mean(1) + self.time_mlp(sincos(t, E, 2 * math.pi, 2 * math.pi * 1e4)))
        tok = self.action_in(x) + self.action_position
        for n1, att, n2, mlp, mod in self.blocks:
            m = mod(c).chunk(6, 1)
            n = n1(tok) * (1 + m[1][:, None]) + m[0][:, None]
            tok = tok + m[2][:, None] * att(n, n)
            tok = tok + m[5][:, None] * mlp(n2(tok) * (1 + m[4][:, None]) + m[3][:, None])
        f = self.final_mod(c).chunk(2, 1)
        return self.action_out(self.final_norm(tok) * (1 + f[1][:, None]) + f[0][:, None])


def chunk(model, m, abar):
    with torch.inference_mode():
        mem = model.encode(torch.randn(1, H, STATE))
        x = torch.randn(m, T, A)
        for t in range(90, -1, -10):
            eps = model(x, torch.full((m,), float(t)), mem)
            x0 = ((x - (1 - abar[t]).sqrt() * eps) / abar[t].sqrt()).clamp(-1, 1)
            ap = abar[t - 10] if t >= 10 else torch.tensor(1.0)
            x = ap.sqrt() * x0 + (1 - ap).sqrt() * eps
        return x


def main():
    torch.set_num_threads(1)
    torch.manual_seed(0)
    model = DiT().eval()
    s = torch.arange(101, dtype=torch.float64) / 100
    ab = torch.cos((s + 0.008) / 1.008 * math.pi / 2) ** 2
    abar = torch.cumprod(1 - torch.clamp(1 - ab[1:] / ab[:-1], max=0.999), 0).float()
    for m in (1, 16):
        for _ in range(5):
            chunk(model, m, abar)
        n = 50
        start = time.perf_counter()
        for _ in range(n):
            chunk(model, m, abar)
        print(f"python_chunk_ms_M{m} {(time.perf_counter() - start) / n * 1e3:.3f}")
    model.train()
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3, weight_decay=1e-6)
    states, actions = torch.randn(4096, H, STATE), torch.randn(4096, T, A) * 0.05
    def step():
        idx = torch.randint(4096, (64,))
        x0 = actions[idx].clamp(-1, 1)
        t = torch.randint(100, (64,))
        noise = torch.randn_like(x0)
        a = abar[t].view(64, 1, 1)
        loss = F.mse_loss(model(a.sqrt() * x0 + (1 - a).sqrt() * noise, t.float(), model.encode(states[idx])), noise)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
    for _ in range(10):
        step()
    n = 150
    start = time.perf_counter()
    for _ in range(n):
        step()
    print(f"python_train_step_ms_B64 {(time.perf_counter() - start) / n * 1e3:.3f}")


if __name__ == "__main__":
    main()
