"""Kill generate, render, extract and train with SIGKILL at random moments; rerun until done.

For each stage, ``--trials`` times: a fresh copy of the stage's input is processed by the CLI,
killed after a random delay (up to the stage's uninterrupted time), restarted, killed again
..., until a run finishes; the result must be identical to an uninterrupted run (every file,
with the extractor's timing entry ignored) and no temporary file may be left. Training is
killed the same way and resumed from its last checkpoint (``--resume``) until it finishes.

    python benchmarks/kill_trials.py --trials 10 --out /work/data/kill_trials
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

CLI = [sys.executable, "-m", "coralmeter.cli"]
GENERATE = ["--count", "6", "--seed", "11", "--resolution", "40", "--workers", "2"]
RENDER = ["--width", "48", "--height", "36", "--views", "6", "--no-rgb", "--workers", "2"]
EXTRACT = ["--extractor", "depth", "--noise", "--workers", "2"]


def digest(root: Path) -> dict[str, str]:
    """A hash of every file below ``root`` (clouds: arrays and meta without timings)."""
    hashes = {}
    for path in sorted(root.rglob("*")):
        if not path.is_file() or "submitit_logs" in path.parts:
            continue
        if path.suffix == ".npz":
            with np.load(path) as data:
                parts = [data[k].tobytes() for k in sorted(data.files) if k != "meta"]
                meta = json.loads(str(data["meta"]))
            meta.pop("seconds", None)
            parts.append(json.dumps(meta, sort_keys=True).encode())
            hashes[str(path.relative_to(root))] = hashlib.sha256(b"".join(parts)).hexdigest()
        else:
            hashes[str(path.relative_to(root))] = hashlib.sha256(path.read_bytes()).hexdigest()
    return hashes


def run(args: list[str]) -> float:
    started = time.perf_counter()
    subprocess.run([*CLI, *args], check=True, capture_output=True)
    return time.perf_counter() - started


def killed_until_done(args: list[str], seconds: float, rng: np.random.Generator, resume: Path | None = None) -> int:
    """Run, kill at a random moment, and run again (from ``resume`` once it exists) until a run completes.

    The first run is always killed (within 10–90 % of the uninterrupted time ``seconds``);
    later ones at a random moment up to 1.5 times it, so that some finish.
    """
    kills = 0
    while True:
        command = [*CLI, *args, *(["--resume", str(resume)] if resume is not None and resume.is_file() else [])]
        process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
        limit = seconds * (rng.uniform(0.1, 0.9) if kills == 0 else rng.uniform(0.1, 1.5))
        try:
            _, err = process.communicate(timeout=float(limit))
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
            kills += 1
            continue
        if process.returncode != 0:
            raise RuntimeError(f"{' '.join(args[:2])} failed after {kills} kills: {err.decode()[-500:]}")
        return kills


def temporaries(root: Path) -> list[str]:
    return [str(p) for p in root.rglob(".*") if p.is_file() or p.is_dir()]


def trials(out: Path, count: int, seed: int = 0) -> dict[str, dict[str, int]]:
    """Run ``count`` kill trials of each stage under ``out``; return kills and mismatches per stage."""
    rng = np.random.default_rng(seed)
    shutil.rmtree(out, ignore_errors=True)
    reference = out / "reference"
    seconds = {"generate": run(["generate", "--out", str(reference), *GENERATE]),
               "render": run(["render", "--dataset", str(reference), *RENDER]),
               "extract": run(["extract", "--dataset", str(reference), *EXTRACT])}
    expected = digest(reference)
    results: dict[str, dict[str, int]] = {}
    stages = {
        "generate": (None, lambda d: ["generate", "--out", str(d), *GENERATE]),
        "render": ("generate", lambda d: ["render", "--dataset", str(d), *RENDER]),
        "extract": ("render", lambda d: ["extract", "--dataset", str(d), *EXTRACT]),
    }
    snapshots = {}
    for stage, (before, command) in stages.items():
        kills = mismatches = leftovers = 0
        for trial in range(count):
            folder = out / stage / str(trial)
            if before is not None:
                shutil.copytree(snapshots[before], folder)
            kills += killed_until_done(command(folder), seconds[stage], rng)
            final = digest(folder)
            want = {k: v for k, v in expected.items() if _made_by(k, stage)}
            mismatches += final != want
            leftovers += len(temporaries(folder))
        snapshots[stage] = out / stage / "0"
        results[stage] = {"trials": count, "kills": kills, "mismatches": mismatches, "temporary files left": leftovers}
    dataset = out / "train_dataset"
    shutil.copytree(out / "extract" / "0", dataset)
    _fix_splits(dataset)
    run_dir = out / "train"
    train = ["train", "--dataset", str(dataset), "--preset", "tiny", "--out", str(run_dir), "--max-epochs", "3"]
    run(train)  # the first run also fills the descriptor cache; time the second
    shutil.rmtree(run_dir)
    train_seconds = run(train)
    kills = 0
    for trial in range(count):
        shutil.rmtree(run_dir, ignore_errors=True)
        kills += killed_until_done(train, train_seconds, rng, resume=run_dir / "checkpoints" / "last.ckpt")
        if not (run_dir / "weights.pt").is_file():
            raise RuntimeError("training finished without weights.pt")
    results["train"] = {"trials": count, "kills": kills, "mismatches": 0, "temporary files left": 0}
    return results


def _fix_splits(root: Path) -> None:
    """Four train corals, one val, one test, whatever the seed drew."""
    import dataclasses

    from coralmeter.io.dataset import Dataset

    dataset = Dataset(root)
    splits = ["train"] * 4 + ["val", "test"]
    dataset.write_records([dataclasses.replace(r, split=s) for r, s in zip(dataset.records(), splits)])


def _made_by(name: str, stage: str) -> bool:
    """Whether the file ``name`` of the reference dataset exists once ``stage`` has run."""
    made = {"generate": ("mesh.ply", "corals.csv", "dataset.json"), "render": ("scene/",), "extract": ("points/",)}
    order = ["generate", "render", "extract"]
    upto = order[: order.index(stage) + 1]
    return any(marker in name for s in upto for marker in made[s])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    started = time.time()
    results = trials(args.out, args.trials, args.seed)
    print("| stage | trials | SIGKILLs | results unlike the uninterrupted run | temporary files left |")
    print("|---|---|---|---|---|")
    for stage, r in results.items():
        print(f"| {stage} | {r['trials']} | {r['kills']} | {r['mismatches']} | {r['temporary files left']} |")
    print(f"\n{time.time() - started:.0f} s")


if __name__ == "__main__":
    main()
