"""PyTorch twin of csgn-nn's comparison command (crates/csgn-nn/benches/nn_compare.rs).

Same three cases of issue 3, same sizes (f32, N=32, C=64, T=64, V=25, K=3, temporal kernel 9), same
losses, 2 threads:
  stgcn   (a) ST-GCN block (graph conv, BN, ReLU, temporal conv, BN, residual, ReLU) forward + backward
  svgc    (b) spatially-varying graph convolution forward + backward
  critic  (c) WGAN-GP critic step for a 4-block critic (gradient penalty with create_graph=True)
  conv    the temporal convolution alone (Conv2d (9, 1)), forward + backward

Usage: python3 bench/torch_nn_bench.py <case> [iterations]; run under /usr/bin/time -v for peak memory.
"""

import statistics
import sys
import time

import torch

torch.set_num_threads(2)
torch.manual_seed(0)
N, C, T, V, K, KT = 32, 64, 64, 25, 3, 9
NTU_PARENTS = [2, 1, 21, 3, 21, 5, 6, 7, 21, 9, 10, 11, 1, 13, 14, 15, 1, 17, 18, 19, 2, 8, 8, 12, 12]


def ntu_partition():
    a = torch.zeros(K, V, V)
    for v in range(V):
        a[0, v, v] = 1.0
    for j in range(1, V):
        p = NTU_PARENTS[j] - 1
        a[1, j, p] = 1.0
        a[2, p, j] = 1.0
    return a / a.sum(dim=(0, 1), keepdim=True)


def ntu_neighbourhoods():
    nb = [[v] for v in range(V)]
    edges = [(j, NTU_PARENTS[j] - 1) for j in range(1, V)] + [(0, 1)]
    for a, b in edges:
        if b not in nb[a]:
            nb[a].append(b)
        if a not in nb[b]:
            nb[b].append(a)
    return nb


class GraphConv(torch.nn.Module):
    def __init__(self, c_in, c_out):
        super().__init__()
        self.conv = torch.nn.Conv2d(c_in, K * c_out, 1)
        self.register_buffer("A", ntu_partition())
        self.edge_importance = torch.nn.Parameter(torch.ones(K, V, V))
        self.c_out = c_out

    def forward(self, x):
        x = self.conv(x)
        n, _, t, v = x.shape
        x = x.view(n, K, self.c_out, t, v)
        return torch.einsum("nkctv,kvw->nctw", x, self.A * self.edge_importance).contiguous()


class StgcnBlock(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.gcn = GraphConv(C, C)
        self.bn1 = torch.nn.BatchNorm2d(C)
        self.tcn = torch.nn.Conv2d(C, C, (KT, 1), padding=(KT // 2, 0))
        self.bn2 = torch.nn.BatchNorm2d(C)

    def forward(self, x):
        h = torch.relu(self.bn1(self.gcn(x)))
        return torch.relu(self.bn2(self.tcn(h)) + x)


class Svgc(torch.nn.Module):
    def __init__(self):
        super().__init__()
        nb = ntu_neighbourhoods()
        self.L = max(len(n) for n in nb)
        gather = [n[l] if l < len(n) else V for n in nb for l in range(self.L)]
        self.register_buffer("gather", torch.tensor(gather))
        self.weight = torch.nn.Parameter(torch.randn(V, C, self.L, C) * 0.05)
        self.bias = torch.nn.Parameter(torch.zeros(V, C))

    def forward(self, x):
        n, c, t, _ = x.shape
        xg = torch.nn.functional.pad(x, (0, 1)).index_select(3, self.gather).view(n, c, t, V, self.L)
        return torch.einsum("nctwl,wolc->notw", xg, self.weight) + self.bias.t()[None, :, None, :]


class Critic(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.blocks = torch.nn.ModuleList()
        for i in range(4):
            self.blocks.append(torch.nn.ModuleList([GraphConv(3 if i == 0 else C, C),
                                                    torch.nn.Conv2d(C, C, (KT, 1), padding=(KT // 2, 0))]))
        self.head = torch.nn.Linear(C, 1)

    def forward(self, x):
        h = x
        for gcn, tcn in self.blocks:
            h = torch.nn.functional.leaky_relu(tcn(torch.nn.functional.leaky_relu(gcn(h), 0.2)), 0.2)
        return self.head(h.mean(dim=(2, 3)))


def main():
    case = sys.argv[1] if len(sys.argv) > 1 else "stgcn"
    iterations = int(sys.argv[2]) if len(sys.argv) > 2 else 10
    x = torch.randn(N, C, T, V)
    if case == "stgcn":
        block = StgcnBlock()
        params = list(block.parameters())

        def run():
            torch.autograd.grad(block(x).square().mean(), params)
    elif case == "svgc":
        layer = Svgc()
        params = list(layer.parameters())

        def run():
            torch.autograd.grad(layer(x).square().mean(), params)
    elif case == "critic":
        critic = Critic()
        params = list(critic.parameters())
        real, fake = torch.randn(N, 3, T, V), torch.randn(N, 3, T, V)

        def run():
            alpha = torch.rand(N, 1, 1, 1)
            x_hat = (alpha * real + (1 - alpha) * fake).requires_grad_(True)
            (g,) = torch.autograd.grad(critic(x_hat).sum(), x_hat, create_graph=True)
            penalty = 10.0 * ((g.flatten(1).norm(dim=1) - 0.1) ** 2).mean()
            loss = critic(fake).mean() - critic(real).mean() + penalty
            torch.autograd.grad(loss, params)
    elif case == "conv":
        xr = x.clone().requires_grad_(True)
        w = (torch.randn(C, C, KT, 1) * 0.05).requires_grad_(True)

        def run():
            y = torch.nn.functional.conv2d(xr, w, padding=(KT // 2, 0))
            torch.autograd.grad(y.square().mean(), [xr, w])
    else:
        sys.exit(f"unknown case {case}: use stgcn, svgc, critic or conv")
    run()  # warm-up
    times = []
    cpu_start = time.process_time()
    for _ in range(iterations):
        start = time.perf_counter()
        run()
        times.append((time.perf_counter() - start) * 1e3)
    cpu_ms = (time.process_time() - cpu_start) * 1e3 / iterations
    times.sort()
    print(f"torch {torch.__version__} {case}: median {statistics.median(times):.1f} ms, "
          f"mean {statistics.fmean(times):.1f} ms, min {times[0]:.1f} ms, CPU {cpu_ms:.1f} ms per iteration "
          f"over {iterations} iterations "
          f"({torch.get_num_threads()} threads)")


if __name__ == "__main__":
    main()
