"""PyTorch twin of csgn-metrics' ST-GCN classifier, for the inference-speed comparison.

Same architecture as `crates/csgn-metrics/src/stgcn.rs`: input BN over V*C channels; blocks of
1x1 conv to K*C_out, graph aggregation einsum('nkctv,kvw->nctw') with edge importance, BN, ReLU,
temporal conv (kernel 9, padding 4, stride s, no bias), BN, dropout, residual (none / identity /
strided 1x1 conv + BN), ReLU; global average pool; linear to classes; softmax. No-grad, eval mode.

Usage (2 threads, as the Rust side):
    python3 bench/torch_classifier_bench.py --config full --batch 256 --batches 3
    python3 bench/torch_classifier_bench.py --config tiny --batch 16 --batches 32 --train
prints snippets per second: of no-grad inference, or with --train of training (train mode, dropout on,
cross-entropy, backward, SGD with momentum 0.9 and weight decay 1e-4, as `classifier_bench ... train`). The NTU-25 spatial partition is replaced by a random column-normalised
(3, 25, 25) tensor: the speed does not depend on its values.
"""
import argparse
import time

import torch
import torch.nn as nn

CONFIGS = {
    "full": [(64, 1, False), (64, 1, True), (64, 1, True), (64, 1, True), (128, 2, True), (128, 1, True),
             (128, 1, True), (256, 2, True), (256, 1, True), (256, 1, True)],
    "small": [(32, 1, False), (32, 1, True), (64, 2, True), (64, 1, True), (128, 2, True), (128, 1, True)],
    "tiny": [(16, 1, False), (32, 2, True), (32, 2, True)],
}
DROPOUT = {"full": 0.5, "small": 0.3, "tiny": 0.1}


class Block(nn.Module):
    def __init__(self, c_in, c_out, stride, residual, a, kernel=9, dropout=0.5):
        super().__init__()
        k = a.shape[0]
        self.register_buffer("a", a)
        self.importance = nn.Parameter(torch.ones_like(a))
        self.gcn = nn.Conv2d(c_in, k * c_out, 1)
        self.tcn = nn.Sequential(
            nn.BatchNorm2d(c_out), nn.ReLU(inplace=True),
            nn.Conv2d(c_out, c_out, (kernel, 1), (stride, 1), ((kernel - 1) // 2, 0), bias=False),
            nn.BatchNorm2d(c_out), nn.Dropout(dropout))
        if not residual:
            self.residual = None
        elif c_in == c_out and stride == 1:
            self.residual = nn.Identity()
        else:
            self.residual = nn.Sequential(nn.Conv2d(c_in, c_out, 1, (stride, 1), bias=False), nn.BatchNorm2d(c_out))
        self.k, self.c_out = k, c_out

    def forward(self, x):
        n, _, t, v = x.shape
        z = self.gcn(x).view(n, self.k, self.c_out, t, v)
        y = torch.einsum("nkctv,kvw->nctw", z, self.a * self.importance)
        y = self.tcn(y)
        if self.residual is not None:
            y = y + self.residual(x)
        return torch.relu(y)


class Stgcn(nn.Module):
    def __init__(self, config, n_classes=12, c_in=3, v=25):
        super().__init__()
        a = torch.rand(3, v, v)
        a = a / a.sum(dim=1, keepdim=True)
        self.data_bn = nn.BatchNorm1d(v * c_in)
        blocks, c = [], c_in
        for c_out, stride, residual in CONFIGS[config]:
            blocks.append(Block(c, c_out, stride, residual, a, dropout=DROPOUT[config]))
            c = c_out
        self.blocks = nn.ModuleList(blocks)
        self.fc = nn.Linear(c, n_classes)

    def forward(self, x, logits=False):
        n, c, t, v = x.shape
        x = x.permute(0, 3, 1, 2).reshape(n, v * c, t)
        x = self.data_bn(x).view(n, v, c, t).permute(0, 2, 3, 1).contiguous()
        for block in self.blocks:
            x = block(x)
        features = x.mean(dim=(2, 3))
        out = self.fc(features)
        return features, (out if logits else torch.softmax(out, dim=1))


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--config", default="full", choices=sorted(CONFIGS))
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--batches", type=int, default=3)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--train", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    model = Stgcn(args.config)
    n_params = sum(p.numel() for p in model.parameters())
    if args.train:
        model.train()
        opt = torch.optim.SGD(model.parameters(), lr=0.1, momentum=0.9, weight_decay=1e-4)
        clips = torch.rand(args.batch * (args.batches + 2), 3, 32, 25) * 2 - 1
        labels = torch.arange(clips.shape[0]) % 12

        def step(i):
            x, y = clips[i * args.batch:(i + 1) * args.batch], labels[i * args.batch:(i + 1) * args.batch]
            _, logits = model(x, logits=True)
            loss = nn.functional.cross_entropy(logits, y)
            opt.zero_grad()
            loss.backward()
            opt.step()

        for i in range(2):  # warm-up
            step(args.batches + i)
        start = time.perf_counter()
        for i in range(args.batches):
            step(i)
        elapsed = time.perf_counter() - start
    else:
        model.eval()
        x = torch.randn(args.batch, 3, 32, 25)
        with torch.no_grad():
            model(x)  # warm-up
            start = time.perf_counter()
            for _ in range(args.batches):
                model(x)
            elapsed = time.perf_counter() - start
    rate = args.batch * args.batches / elapsed
    mode = "training" if args.train else "inference"
    print(f"torch {torch.__version__} {mode} config={args.config} params={n_params} batch={args.batch} "
          f"threads={args.threads}: {rate:.1f} snippets/s ({elapsed / args.batches:.3f} s per batch)")


if __name__ == "__main__":
    main()
