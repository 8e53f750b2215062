"""The same CVAE training step as `cargo bench --bench model`, in PyTorch on CPU, for a speed ratio.

Same network (paper size, per-grasp and shared-cloud variants, layer norm, the split first
layer), same batch (32 grasps, 1024 points, 4 clouds x 8 grasps for shared-cloud), same loss
(10 L1 + 0.01 KL) and Adam. FPS and ball query run once in numpy beforehand: like the Rust
figure "network ms/step", this times forward + backward + Adam only.

    python3 benches/pytorch/cvae_step.py [steps] [shared|per]

The second argument times one variant only, as `cargo bench --bench model -- shared`.
"""

import sys
import time

import numpy as np
import torch
from torch import nn

SA_CFG = [(128, 0.02, 64, [32, 32, 64]), (32, 0.04, 128, [64, 64, 128]), (None, 0.1, 0, [128, 128, 256])]
FC = [512, 512]
LATENT = 3
N = 1024
SCALE = 0.1


def fps(x, m):
    d = np.full(len(x), np.inf, dtype=np.float32)
    chosen = [0]
    for _ in range(m - 1):
        d = np.minimum(d, ((x - x[chosen[-1]]) ** 2).sum(1))
        chosen.append(int(np.argmax(d)))
    return np.array(chosen)


def ball(x, c, r, k):
    out = np.empty((len(c), k), dtype=np.int64)
    for i, ci in enumerate(c):
        inside = np.nonzero(((x - ci) ** 2).sum(1) < r * r)[0][:k]
        out[i, : len(inside)] = inside
        out[i, len(inside):] = inside[0]
    return out


def group(points):
    """Per level: (neighbour rows, scaled offsets, S, K) for one cloud."""
    levels, x = [], points
    for m, r, k, _ in SA_CFG:
        if m is None:
            levels.append((None, x / r, 1, len(x)))
        else:
            c = x[fps(x, m)]
            nb = ball(x, c, r, k)
            levels.append((nb.reshape(-1), ((x[nb] - c[:, None, :]) / r).reshape(-1, 3), m, k))
            x = c
    return levels


def stack(groups, counts):
    """Batch tensors for clouds `groups` (per-level offsets of previous-level sizes `counts`)."""
    out = []
    for l in range(len(SA_CFG)):
        idx = None
        if groups[0][l][0] is not None:
            idx = torch.from_numpy(np.concatenate([g[l][0] + b * counts[l] for b, g in enumerate(groups)]))
        off = torch.from_numpy(np.concatenate([g[l][1] for g in groups]).astype(np.float32))
        out.append((idx, off, groups[0][l][2], groups[0][l][3]))
    return out


class SA(nn.Module):
    def __init__(self, d_feat, d_cond, mlp):
        super().__init__()
        self.feat = nn.Linear(d_feat, mlp[0])
        self.off = nn.Linear(3, mlp[0], bias=False)
        self.cond = nn.Linear(d_cond, mlp[0], bias=False) if d_cond else None
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(mlp, mlp[1:]))
        self.norms = nn.ModuleList(nn.LayerNorm(w) for w in mlp)

    def forward(self, f, level, cond):
        idx, off, s, k = level
        p = self.feat(f)
        if idx is not None:
            p = p[idx]
        h = p + self.off(off)
        b = h.shape[0] // (s * k)
        h = h.view(b, s * k, -1)
        if self.cond is not None and cond is not None:
            h = h + self.cond(cond).unsqueeze(1)
        h = torch.relu(self.norms[0](h))
        for lin, ln in zip(self.layers, self.norms[1:]):
            h = torch.relu(ln(lin(h)))
        return h.reshape(b * s, k, -1).max(1).values


class PointNet2(nn.Module):
    def __init__(self, d_cond):
        super().__init__()
        levels, d = [], 3
        for i, (_, _, _, mlp) in enumerate(SA_CFG):
            levels.append(SA(d, d_cond if i == 0 else 0, mlp))
            d = mlp[-1]
        self.levels = nn.ModuleList(levels)

    def forward(self, normals, levels, cond):
        f = normals
        for i, (sa, lv) in enumerate(zip(self.levels, levels)):
            f = sa(f, lv, cond if i == 0 else None)
        return f


def mlp(d_in, d_out):
    layers, d = [], d_in
    for w in FC:
        layers += [nn.Linear(d, w), nn.LayerNorm(w), nn.ReLU()]
        d = w
    return nn.Sequential(*layers, nn.Linear(d, d_out))


class Cvae(nn.Module):
    def __init__(self, shared):
        super().__init__()
        self.shared = shared
        g = SA_CFG[-1][3][-1]
        if shared:
            self.cloud = PointNet2(0)
            self.enc, self.dec = mlp(g + 9, 2 * LATENT), mlp(g + LATENT, 9)
        else:
            self.enc_cloud, self.dec_cloud = PointNet2(9), PointNet2(LATENT)
            self.enc, self.dec = mlp(g, 2 * LATENT), mlp(g, 9)

    def forward(self, normals, levels, cloud_of, grasp, eps):
        if self.shared:
            f = self.cloud(normals, levels, None)[cloud_of]
            out = self.enc(torch.cat([f, grasp / SCALE], 1))
        else:
            out = self.enc(self.enc_cloud(normals, levels, grasp / SCALE))
        mu, logvar = out[:, :LATENT], out[:, LATENT:]
        z = mu + torch.exp(0.5 * logvar) * eps
        if self.shared:
            pred = self.dec(torch.cat([f, z], 1)) * SCALE
        else:
            pred = self.dec(self.dec_cloud(normals, levels, z)) * SCALE
        return pred, mu, logvar


def main():
    steps = int(sys.argv[1]) if len(sys.argv) > 1 else 5
    torch.set_num_threads(int(__import__("os").environ.get("TORCH_THREADS", "2")))
    rng = np.random.default_rng(0)
    clouds = []
    for _ in range(4):
        t = rng.uniform(0, 2 * np.pi, N)
        pts = np.stack([0.033 * np.cos(t), 0.033 * np.sin(t), rng.uniform(0, 0.1, N)], 1).astype(np.float32)
        pts -= pts.mean(0)
        nrm = np.stack([np.cos(t), np.sin(t), np.zeros(N)], 1).astype(np.float32)
        clouds.append((pts, nrm, group(pts)))
    counts = [N, 128, 32]
    print(f"pytorch {torch.__version__}, threads {torch.get_num_threads()}")
    only = sys.argv[2].lower() if len(sys.argv) > 2 else None
    for shared in (False, True):
        name = "SharedCloud" if shared else "PerGrasp"
        if only is not None and only not in name.lower():
            continue
        torch.manual_seed(0)
        model = Cvae(shared)
        opt = torch.optim.Adam(model.parameters(), lr=2e-4)
        members = [c for c in range(4) for _ in range(8)]
        per = list(range(4)) if shared else members
        normals = torch.from_numpy(np.concatenate([clouds[c][1] for c in per]))
        levels = stack([clouds[c][2] for c in per], counts)
        cloud_of = torch.tensor(members) if shared else torch.arange(32)
        grasp = torch.randn(32, 9) * 0.03
        eps = torch.randn(32, LATENT)

        def step():
            pred, mu, logvar = model(normals, levels, cloud_of, grasp, eps)
            kl = (-0.5 * (1 + logvar - mu ** 2 - logvar.exp()).sum(1)).mean()
            loss = 10 * (pred - grasp).abs().mean() + 0.01 * kl
            opt.zero_grad()
            loss.backward()
            opt.step()
            return loss.item()

        step()
        t0 = time.perf_counter()
        for _ in range(steps):
            loss = step()
        dt = (time.perf_counter() - t0) / steps
        print(f"pytorch train {name:<12} batch 32: {1e3 * dt:7.1f} ms/step, {32 / dt:6.1f} grasps/s (network only; loss {loss:.3f})")


if __name__ == "__main__":
    main()
