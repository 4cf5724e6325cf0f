"""PyTorch twin of one CSGN training iteration (crates/csgn-train/benches/csgn_step.rs).

One iteration as csgn-train's `Trainer::train_step`: n_critic = 5 critic updates, each with the WGAN-GP
penalty 10 * mean((|grad_x D(x_hat)| - 0.1)^2) differentiated a second time (create_graph=True); one
generator update (-mean D(G(z))); one update of the inverse mapping H by the latent cycle loss
mean |H(G(z)) - z| (inverse = "joint"); Adam(2e-4, betas 0.5 and 0.999) on each network; batch 32,
64 frames, f32, 2 threads.

The architecture is read from a spec that csgn-train writes (the same pyramid matrices, partition
tensors, neighbourhood lists, channels, kernels and strides), built layer by layer, and checked
against csgn-train's parameter list (every name's shape, in order):

    cargo bench -p csgn-train --bench csgn_step -- export tiny /tmp/csgn_tiny.json
    OMP_NUM_THREADS=2 python3 bench/torch_csgn_bench.py /tmp/csgn_tiny.json [iterations]

Differences that do not change the work: the latents are standard normal draws instead of csgn-gp's
GP prior samples, and the real clips are uniform noise in [-1, 1] instead of synthetic NTU clips.
"""

import json
import statistics
import sys
import time

import torch
import torch.nn.functional as F

torch.set_num_threads(2)
torch.manual_seed(0)


class SharedGraphConv(torch.nn.Module):
    """csgn-nn's GraphConv: a 1x1 convolution to K * C_out channels, then sum_k X_k (A_k * M_k)."""

    def __init__(self, spec):
        super().__init__()
        a = torch.tensor(spec["partition"], dtype=torch.float32)
        self.k, self.c_out = a.shape[0], spec["c_out"]
        self.weight = torch.nn.Parameter(torch.empty(self.k * self.c_out, spec["c_in"]))
        self.bias = torch.nn.Parameter(torch.empty(self.k * self.c_out))
        bound = 1.0 / spec["c_in"] ** 0.5
        torch.nn.init.uniform_(self.weight, -bound, bound)
        torch.nn.init.uniform_(self.bias, -bound, bound)
        self.register_buffer("A", a)
        self.edge_importance = torch.nn.Parameter(torch.ones_like(a)) if spec["edge_importance"] else None

    def names(self):
        return ["weight", "bias"] + (["edge_importance"] if self.edge_importance is not None else [])

    def forward(self, x):
        n, c, t, v = x.shape
        h = F.conv2d(x, self.weight[:, :, None, None], self.bias)
        h = h.view(n, self.k, self.c_out, t, v)
        a = self.A * self.edge_importance if self.edge_importance is not None else self.A
        return torch.einsum("nkctv,kvw->nctw", h, a)


class VaryingGraphConv(torch.nn.Module):
    """csgn-nn's SpatiallyVaryingGraphConv: per output vertex, its own weights for each neighbour."""

    def __init__(self, spec):
        super().__init__()
        nb = spec["neighbourhoods"]
        self.n_in, self.n_out, self.length = spec["n_in"], len(nb), max(len(x) for x in nb)
        gather = [x[l] if l < len(x) else self.n_in for x in nb for l in range(self.length)]
        self.register_buffer("gather", torch.tensor(gather))
        c_in, c_out = spec["c_in"], spec["c_out"]
        weight = torch.zeros(self.n_out, c_out, self.length, c_in)
        bias = torch.empty(self.n_out, c_out)
        for w, x in enumerate(nb):
            bound = 1.0 / (len(x) * c_in) ** 0.5
            weight[w, :, : len(x), :].uniform_(-bound, bound)
            bias[w].uniform_(-bound, bound)
        self.weight = torch.nn.Parameter(weight)
        self.bias = torch.nn.Parameter(bias)

    def names(self):
        return ["weight", "bias"]

    def forward(self, x):
        n, c, t, _ = x.shape
        xg = F.pad(x, (0, 1)).index_select(3, self.gather).view(n, c, t, self.n_out, self.length)
        return torch.einsum("nctwl,wolc->notw", xg, self.weight) + self.bias.t()[None, :, None, :]


class StConv(torch.nn.Module):
    """Conv_st: the spatial graph convolution, then the (K_t, 1) temporal convolution with a stride."""

    def __init__(self, spec):
        super().__init__()
        s = spec["spatial"]
        self.spatial = None
        if s is not None:
            self.spatial = SharedGraphConv(s) if s["kind"] == "shared" else VaryingGraphConv(s)
        t = spec["temporal"]
        self.temporal = torch.nn.Conv2d(t["c_in"], t["c_out"], (t["kernel"], 1), stride=(t["stride"], 1),
                                        padding=(t["padding"], 0))

    def names(self):
        out = [f"gcn.{n}" for n in self.spatial.names()] if self.spatial is not None else []
        return out + ["tcn.weight", "tcn.bias"]

    def params(self):
        out = [getattr(self.spatial, n) for n in self.spatial.names()] if self.spatial is not None else []
        return out + [self.temporal.weight, self.temporal.bias]

    def forward(self, x):
        if self.spatial is not None:
            x = self.spatial(x)
        return self.temporal(x)


def vertex_map(matrix):
    """A constant (V_out, V_in) map along the vertex axis, as csgn-nn's VertexMap (x @ M^T)."""
    return None if matrix is None else torch.tensor(matrix, dtype=torch.float32).t().contiguous()


class Generator(torch.nn.Module):
    def __init__(self, spec, slope):
        super().__init__()
        self.slope = slope
        self.ups = [b["temporal_up"] for b in spec["blocks"]]
        self.maps = [vertex_map(b["graph_up"]) for b in spec["blocks"]]
        self.convs = torch.nn.ModuleList(StConv(b["conv"]) for b in spec["blocks"])
        self.bns = torch.nn.ModuleList(torch.nn.BatchNorm2d(b["bn"]) for b in spec["blocks"])
        self.out = StConv(spec["out"])

    def named_list(self):
        out = []
        for b, (conv, bn) in enumerate(zip(self.convs, self.bns)):
            out += [(f"blocks.{b}.conv.{n}", p) for n, p in zip(conv.names(), conv.params())]
            out += [(f"blocks.{b}.bn.weight", bn.weight), (f"blocks.{b}.bn.bias", bn.bias)]
        out += [(f"out.{n}", p) for n, p in zip(self.out.names(), self.out.params())]
        return out

    def forward(self, z):
        n, c0, t0 = z.shape
        x = z.view(n, c0, t0, 1)
        for up, m, conv, bn in zip(self.ups, self.maps, self.convs, self.bns):
            if up:
                x = x.repeat_interleave(2, dim=2)
            if m is not None:
                x = x @ m
            x = F.leaky_relu(bn(conv(x)), self.slope)
        return torch.tanh(self.out(x))


class Encoder(torch.nn.Module):
    def __init__(self, spec, slope):
        super().__init__()
        self.slope = slope
        self.input = StConv(spec["input"])
        self.convs = torch.nn.ModuleList(StConv(b["conv"]) for b in spec["blocks"])
        self.maps = [vertex_map(b["coarsen"]) for b in spec["blocks"]]
        self.acts = [b["activation"] for b in spec["blocks"]]
        fc = spec["fc"]
        self.fc = torch.nn.Linear(fc["n_in"], fc["n_out"]) if fc is not None else None

    def named_list(self):
        out = [(f"input.{n}", p) for n, p in zip(self.input.names(), self.input.params())]
        for b, conv in enumerate(self.convs):
            out += [(f"blocks.{b}.conv.{n}", p) for n, p in zip(conv.names(), conv.params())]
        if self.fc is not None:
            out += [("fc.weight", self.fc.weight), ("fc.bias", self.fc.bias)]
        return out

    def forward(self, x):
        h = F.leaky_relu(self.input(x), self.slope)
        for conv, m, act in zip(self.convs, self.maps, self.acts):
            h = conv(h)
            if m is not None:
                h = h @ m
            if act:
                h = F.leaky_relu(h, self.slope)
        n = h.shape[0]
        if self.fc is not None:
            return self.fc(h.reshape(n, -1)).view(n)
        return h.reshape(n, h.shape[1], -1)


def check_parameters(name, net, expected, expected_count):
    # Conv2d stores the (K_t, 1) kernel with a trailing axis of length one; csgn-nn stores (C_out, C_in, K_t).
    ours = [(n, list(p.shape)[:3] if n.endswith("tcn.weight") else list(p.shape)) for n, p in net.named_list()]
    theirs = [(n, list(s)) for n, s in expected]
    if ours != theirs:
        for a, b in zip(ours, theirs):
            if a != b:
                sys.exit(f"{name}: parameter mismatch: torch {a} vs csgn-train {b}")
        sys.exit(f"{name}: {len(ours)} parameters in torch, {len(theirs)} in csgn-train")
    count = sum(p.numel() for _, p in net.named_list())
    if count != expected_count or count != sum(p.numel() for p in net.parameters()):
        sys.exit(f"{name}: {count} scalars in torch, {expected_count} in csgn-train")
    return count


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    spec = json.load(open(sys.argv[1]))
    iterations = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    slope = spec["leaky_slope"]
    tr = spec["training"]
    gen = Generator(spec["generator"], slope)
    critic = Encoder(spec["critic"], slope)
    inverse = Encoder(spec["inverse"], slope)
    counts = [check_parameters(name, net, spec["parameters"][name], spec["num_parameters"][name])
              for name, net in [("generator", gen), ("critic", critic), ("inverse", inverse)]]
    adam = lambda net: torch.optim.Adam(net.parameters(), lr=tr["lr"], betas=tuple(tr["betas"]))
    opt_g, opt_d, opt_h = adam(gen), adam(critic), adam(inverse)
    b, c0, t0 = tr["batch_size"], spec["generator"]["latent_channels"], tr["latent_len"]
    shape = (b, spec["out_channels"], tr["seq_len"], spec["n_joints"])
    pool = torch.rand(64, *shape[1:]) * 2 - 1

    def real_batch():
        return pool[torch.randint(0, pool.shape[0], (b,))]

    def critic_step():
        real = real_batch()
        z = torch.randn(b, c0, t0)
        with torch.no_grad():
            fake = gen(z)
        eps = torch.rand(b, 1, 1, 1)
        x_hat = (eps * real + (1 - eps) * fake).requires_grad_(True)
        d_real, d_fake = critic(real).mean(), critic(fake).mean()
        (g,) = torch.autograd.grad(critic(x_hat).sum(), x_hat, create_graph=True)
        penalty = tr["gp_weight"] * ((g.reshape(b, -1).norm(dim=1) - tr["gp_target"]) ** 2).mean()
        loss = d_fake - d_real + penalty
        opt_d.zero_grad(set_to_none=True)
        grads = torch.autograd.grad(loss, list(critic.parameters()))
        for p, gp in zip(critic.parameters(), grads):
            p.grad = gp
        opt_d.step()

    def train_step():
        for _ in range(tr["n_critic"]):
            critic_step()
        z = torch.randn(b, c0, t0)
        fake = gen(z)
        loss_g = -critic(fake).mean()
        grads = torch.autograd.grad(loss_g, list(gen.parameters()))
        for p, gp in zip(gen.parameters(), grads):
            p.grad = gp
        opt_g.step()
        if tr["inverse_joint"]:
            fake = fake.detach()
            loss_h = tr["cycle_weight"] * (inverse(fake) - z).abs().mean()
            if tr["data_cycle_weight"] > 0:
                real = real_batch()
                loss_h = loss_h + tr["data_cycle_weight"] * (gen(inverse(real)) - real).abs().mean()
            grads = torch.autograd.grad(loss_h, list(inverse.parameters()))
            for p, gp in zip(inverse.parameters(), grads):
                p.grad = gp
            opt_h.step()

    start = time.perf_counter()
    train_step()  # warm-up
    warmup = time.perf_counter() - start
    times = []
    cpu_start = time.process_time()
    for _ in range(iterations):
        start = time.perf_counter()
        train_step()
        times.append(time.perf_counter() - start)
    cpu = (time.process_time() - cpu_start) / iterations
    times.sort()
    print(f"torch {torch.__version__} {spec['preset']}: per-iteration median {statistics.median(times):.3f} s, "
          f"min {times[0]:.3f} s, CPU {cpu:.3f} s over {iterations} (warm-up {warmup:.3f} s; {torch.get_num_threads()} threads; "
          f"G {counts[0]} D {counts[1]} H {counts[2]} parameters, matching csgn-train)")


if __name__ == "__main__":
    main()
