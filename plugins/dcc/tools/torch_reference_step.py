"""Times one reference-style DCC step in PyTorch (CPU) for the side-by-side figures in
docs/dcc.md: the network written from the architecture in docs/dcc.md (state_dict names of
the golden weights), run the way the reference's `step()` runs it: every counterfactual copy
materialised and encoded, GRU, dueling Q, dense request/reply attention over all agents.

  python3 torch_reference_step.py WEIGHTS.safetensors --agents 64 --samples 510 --pairs 47

Inputs are synthetic (random binary observations, copies spread over the agents, `pairs`
random requests); the cost does not depend on the values. Prints ms per step (median).
"""
import argparse, math, time
import torch
import torch.nn as nn
import torch.nn.functional as F
from safetensors.torch import load_file

H, A, HEADS, D, PE = 256, 5, 4, 32, 16


class CommLayer(nn.Module):
    def __init__(self, cells):
        super().__init__()
        self.norm = nn.LayerNorm(H)
        self.position_embeddings = nn.Linear(cells, PE)
        self.message_key = nn.Linear(H + PE, HEADS * D)
        self.message_value = nn.Linear(H + PE, HEADS * D)
        self.hidden_query = nn.Linear(H, HEADS * D)
        self.head_agg = nn.Linear(HEADS * D, HEADS * D)
        self.update = nn.GRUCell(HEADS * D, H)

    def forward(self, hidden, pos_index, mask):
        # hidden n×H; pos_index n×n (sender, receiver) one-hot index; mask n×n bool [sender, receiver]
        n = hidden.size(0)
        x = self.norm(hidden)
        onehot = F.one_hot(pos_index.reshape(-1), self.position_embeddings.in_features).float()
        pe = self.position_embeddings(onehot).view(n, n, PE)
        msg = torch.cat((x.unsqueeze(1).expand(n, n, H), pe), dim=2)
        q = self.hidden_query(x).view(1, n, HEADS, D)
        k = self.message_key(msg).view(n, n, HEADS, D)
        v = self.message_value(msg).view(n, n, HEADS, D)
        score = (q * k).sum(3, keepdim=True) / math.sqrt(D)
        score = score.masked_fill((~mask).view(n, n, 1, 1), torch.finfo(score.dtype).min)
        w = F.softmax(score, dim=0)
        agg = self.head_agg((v * w).sum(0).view(n, HEADS * D))
        upd = self.update(agg, hidden)
        return torch.where(mask.any(0).view(n, 1), upd, hidden)


class Dcc(nn.Module):
    def __init__(self, fov, widths):
        super().__init__()
        layers, cin = [], 6
        for w in widths:
            layers += [nn.Conv2d(cin, w, 3), nn.LeakyReLU(0.2)]
            cin = w
        layers.append(nn.Flatten())
        self.obs_encoder = nn.Sequential(*layers)
        self.recurrent = nn.GRUCell(H + A, H)
        self.comm = nn.Module()
        self.comm.request_comm = CommLayer(fov * fov)
        self.comm.reply_comm = CommLayer(fov * fov)
        self.adv = nn.Linear(H, A)
        self.state = nn.Linear(H, 1)

    def q(self, h):
        a = self.adv(h)
        return self.state(h) + a - a.mean(1, keepdim=True)

    @torch.no_grad()
    def step(self, obs, owner, last_act, hidden, pos_index, mask):
        latent = torch.cat((self.obs_encoder(obs), last_act[owner]), 1)
        h = self.recurrent(latent, hidden[owner])
        torch.argmax(self.q(h), 1)
        first = torch.zeros(hidden.size(0), dtype=torch.long)
        first[1:] = torch.cumsum(torch.bincount(owner, minlength=hidden.size(0)), 0)[:-1]
        h = h[first]
        h = self.comm.request_comm(h, pos_index, mask)
        h = self.comm.reply_comm(h, pos_index.t(), mask.t())
        return torch.argmax(self.q(h), 1), h


def main():
    p = argparse.ArgumentParser()
    p.add_argument("weights")
    p.add_argument("--fov", type=int, default=9)
    p.add_argument("--agents", type=int, required=True)
    p.add_argument("--samples", type=int, required=True)
    p.add_argument("--pairs", type=int, default=0)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--reps", type=int, default=30)
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    g = torch.Generator().manual_seed(0)
    sd = load_file(a.weights)
    widths = [sd[f"obs_encoder.{2 * k}.weight"].shape[0] for k in range((a.fov - 1) // 2)]
    net = Dcc(a.fov, widths)
    net.load_state_dict(sd)
    n, s = a.agents, max(a.samples, a.agents)
    owner = torch.sort(torch.cat((torch.arange(n), torch.randint(0, n, (s - n,), generator=g))))[0]
    obs = (torch.rand(s, 6, a.fov, a.fov, generator=g) < 0.3).float()
    last = F.one_hot(torch.randint(0, A, (n,), generator=g), A).float()
    hidden = torch.randn(n, H, generator=g)
    pos_index = torch.randint(0, a.fov * a.fov, (n, n), generator=g)
    mask = torch.zeros(n, n, dtype=torch.bool)
    idx = torch.randperm(n * n, generator=g)[: a.pairs]
    mask.view(-1)[idx] = True
    mask.fill_diagonal_(False)
    for _ in range(3):
        net.step(obs, owner, last, hidden, pos_index, mask)
    times = []
    for _ in range(a.reps):
        t = time.perf_counter()
        net.step(obs, owner, last, hidden, pos_index, mask)
        times.append(time.perf_counter() - t)
    times.sort()
    print(f"agents {n} samples {s} pairs {a.pairs} threads {a.threads}: {times[len(times) // 2] * 1e3:.3f} ms per step (median of {a.reps})")


if __name__ == "__main__":
    main()
