"""Train-step time and peak memory of the efficient DGCNN against the original-style reference.

Each configuration runs in a fresh subprocess so that its peak resident set size
(``ru_maxrss``) is its own; "step MiB" is that peak minus the RSS before the first step
(model, optimiser and input already allocated). The reference builds (N × N) distance
matrices and (B, 2C, N, k) edge tensors, so configurations whose estimated memory exceeds
``--max-reference-gb`` are reported as skipped instead of being run.

Usage: nice python benchmarks/edgeconv.py [--points 1024 4096 40000] [--threads 2]
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def reference_estimate_gb(n_points: int, k: int, channels: tuple[int, ...], in_channels: int, train: bool) -> float:
    """Rough float32 memory of the reference: kept edge tensors (train) or the largest layer."""
    widths = (in_channels, *channels)
    per_layer = [(2 * c_in + (3 if train else 1) * c_out) * n_points * k * 4 for c_in, c_out in zip(widths, widths[1:])]
    distance = 3 * n_points * n_points * 4  # inner products and two temporaries of the (N, N) distances
    return ((sum(per_layer) if train else max(per_layer)) + distance) / 1e9


def run_one(impl: str, n_points: int, mode: str, repeats: int, threads: int) -> dict:
    """Measure one configuration in this process (called in a subprocess)."""
    import torch

    torch.set_num_threads(threads)
    sys.path.insert(0, str(REPO / "tests" / "models"))
    from reference_dgcnn import ReferenceDGCNN

    from coralmeter.models.base import RegressionHead
    from coralmeter.models.dgcnn import DGCNN, DGCNNConfig

    torch.manual_seed(0)
    config = DGCNNConfig()
    backbone = DGCNN(config) if impl == "efficient" else ReferenceDGCNN(config)
    model = torch.nn.Sequential(backbone, RegressionHead(config.embedding_dim))
    optimiser = torch.optim.AdamW(model.parameters(), lr=1.6e-4, weight_decay=1e-4)
    x = torch.rand(1, n_points, 4) - 0.5
    baseline = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss

    def step() -> None:
        if mode == "train":
            optimiser.zero_grad()
            model(x).square().sum().backward()
            optimiser.step()
        else:
            with torch.no_grad():
                model(x)

    model.train(mode == "train")
    if n_points <= 10000:
        step()  # warm-up: allocator, thread pool and optimiser state
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        step()
        times.append(time.perf_counter() - start)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return {"seconds": min(times), "step_mib": (peak - baseline) / 1024, "peak_mib": peak / 1024}


def measure(impl: str, n_points: int, mode: str, repeats: int, threads: int) -> dict:
    """Run :func:`run_one` in a fresh interpreter and parse its JSON line."""
    command = [sys.executable, __file__, "--child", impl, str(n_points), mode, str(repeats), "--threads", str(threads)]
    done = subprocess.run(command, capture_output=True, text=True, cwd=REPO)
    if done.returncode != 0:
        return {"error": done.stderr.strip().splitlines()[-1] if done.stderr.strip() else f"exit {done.returncode}"}
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, nargs="+", default=[1024, 4096, 40000])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=2, help="timed steps per configuration (best is shown)")
    parser.add_argument("--max-reference-gb", type=float, default=20.0)
    parser.add_argument("--child", nargs=4, metavar=("IMPL", "POINTS", "MODE", "REPEATS"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        impl, n_points, mode, repeats = args.child
        print(json.dumps(run_one(impl, int(n_points), mode, int(repeats), args.threads)))
        return

    from coralmeter.models.dgcnn import DGCNNConfig

    config = DGCNNConfig()
    print(f"DGCNN k={config.k} channels={config.channels} batch 1, {args.threads} threads; "
          "time = best step, MiB = peak RSS growth during the steps", flush=True)
    print(f"{'points':>7} {'mode':>6} | {'reference':^28} | {'efficient':^28} | speed  memory", flush=True)
    for n_points in args.points:
        for mode in ("train", "infer"):
            results = {}
            for impl in ("reference", "efficient"):
                estimate = reference_estimate_gb(n_points, config.k, config.channels, config.in_channels, mode == "train")
                if impl == "reference" and estimate > args.max_reference_gb:
                    results[impl] = {"error": f"skipped: estimated {estimate:.0f} GB"}
                    continue
                repeats = 1 if n_points > 10000 else args.repeats
                results[impl] = measure(impl, n_points, mode, repeats, args.threads)
            print(format_row(n_points, mode, results), flush=True)


def format_row(n_points: int, mode: str, results: dict) -> str:
    """One table line: time and step memory of both, and the ratios."""
    def cell(result: dict) -> str:
        if "error" in result:
            return f"{result['error']:>28}"
        return f"{result['seconds']:9.2f} s {result['step_mib']:9.0f} MiB     "

    ref, eff = results["reference"], results["efficient"]
    ratio = ""
    if "error" not in ref and "error" not in eff:
        ratio = f"{ref['seconds'] / eff['seconds']:6.1f}x {ref['step_mib'] / max(eff['step_mib'], 1):6.1f}x"
    return f"{n_points:>7} {mode:>6} | {cell(ref)} | {cell(eff)} | {ratio}"


if __name__ == "__main__":
    main()
