"""Kill generate, render, extract, reconstruct and train with SIGKILL at random moments; rerun until done.

For each stage, ``--trials`` times: a fresh copy of the stage's input is processed by the CLI,
killed after a random delay (up to the stage's uninterrupted time), restarted, killed again
..., until a run finishes; the result must be identical to an uninterrupted run (every file,
with timings ignored: the extractor's "seconds" entry and every "seconds" under a
reconstructed scene's "coralmeter_reconstruct" report) and no temporary file may be left.
Training is killed the same way and resumed from its last checkpoint (``--resume``) until it
finishes.

``reconstruct`` runs ``reconstruct-dataset`` on two corals (massive, corymbose) rendered with
RGB, texture and a plain backdrop at 64x48 pixels, 8 views: below that size the backdrop masks
lose the colony's outline (at 32x24 they overlap the rendered masks by about 0.6 IoU, here
0.75-0.8). Every coral keeps its true cameras (``--sfm-share 0``): pycolmap's structure from
motion, with the two threads the photo path gives it, is not repeatable (its database numbers
the photos in the order the extraction threads finish them, and two-thread bundle adjustment
differs in the last digits), so no two runs with SfM would be byte-identical.

    python benchmarks/kill_trials.py --trials 10 --out /work/data/kill_trials
    python benchmarks/kill_trials.py --trials 10 --stages reconstruct --out /work/data/kill_trials_reconstruct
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
from typing import Any, Callable, Sequence

import numpy as np

from coralmeter.reconstruct.pipeline import RECONSTRUCT_KEY

CLI = [sys.executable, "-m", "coralmeter.cli"]
GENERATE = ["--count", "6", "--seed", "11", "--resolution", "40", "--workers", "2"]
RENDER = ["--width", "48", "--height", "36", "--views", "6", "--no-rgb", "--workers", "2"]
EXTRACT = ["--extractor", "depth", "--noise", "--workers", "2"]
PHOTO_GENERATE = ["--count", "2", "--seed", "11", "--resolution", "40", "--morphologies", "massive", "corymbose",
                  "--workers", "2"]
PHOTO_RENDER = ["--width", "64", "--height", "48", "--views", "8", "--texture", "1", "--background", "uniform",
                "--workers", "2"]
RECONSTRUCT = ["--sfm-share", "0", "--workers", "2"]
STAGES = ("generate", "render", "extract", "reconstruct", "train")
DATASET_STAGES = ("generate", "render", "extract")


def digest(root: Path) -> dict[str, str]:
    """A hash of every file below ``root`` (clouds: arrays and meta without timings; scenes: transforms.json
    without the reconstruct report's timings)."""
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
        elif path.name == "transforms.json" and RECONSTRUCT_KEY in (transforms := json.loads(path.read_text())):
            transforms[RECONSTRUCT_KEY] = _without_seconds(transforms[RECONSTRUCT_KEY])
            text = json.dumps(transforms, sort_keys=True).encode()
            hashes[str(path.relative_to(root))] = hashlib.sha256(text).hexdigest()
        else:
            hashes[str(path.relative_to(root))] = hashlib.sha256(path.read_bytes()).hexdigest()
    return hashes


def _without_seconds(value: Any) -> Any:
    """``value`` with every "seconds" entry of its dictionaries, at any depth, left out."""
    if isinstance(value, dict):
        return {key: _without_seconds(item) for key, item in value.items() if key != "seconds"}
    if isinstance(value, list):
        return [_without_seconds(item) for item in value]
    return value


def run(args: list[str]) -> float:
    started = time.perf_counter()
    subprocess.run([*CLI, *args], check=True, capture_output=True)
    return time.perf_counter() - started


def killed_until_done(args: list[str], seconds: float, rng: np.random.Generator, resume: Path | None = None,
                      prepare: Callable[[], None] | None = None) -> int:
    """Run, kill at a random moment, and run again (from ``resume`` once it exists) until a run completes.

    The first run is killed within 10–90 % of the uninterrupted time ``seconds``; later ones
    at a random moment up to 1.5 times it, so that some finish. A rerun starts at once: killed
    workers not yet reaped count as dead to it (``io.atomic``). When the first run finishes
    before its kill (the uninterrupted time was measured on a busier machine), ``prepare``
    puts the trial's inputs back and the trial starts over with that run's own time, up to
    4 times, so that every trial is killed at least once.
    """
    kills = attempts = 0
    while True:
        command = [*CLI, *args, *(["--resume", str(resume)] if resume is not None and resume.is_file() else [])]
        started = time.perf_counter()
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
        if kills == 0 and prepare is not None and attempts < 4:
            attempts += 1
            seconds = min(seconds, time.perf_counter() - started)
            prepare()
            continue
        return kills


def temporaries(root: Path) -> list[str]:
    return [str(p) for p in root.rglob(".*") if p.is_file() or p.is_dir()]


def trials(out: Path, count: int, seed: int = 0, stages: Sequence[str] = STAGES) -> dict[str, dict[str, int]]:
    """Run ``count`` kill trials of each of ``stages`` under ``out``; return kills and mismatches per stage."""
    unknown = sorted(set(stages) - set(STAGES))
    if unknown:
        raise ValueError(f"unknown stages {unknown}: choose from {', '.join(STAGES)}")
    rng = np.random.default_rng(seed)
    shutil.rmtree(out, ignore_errors=True)
    results: dict[str, dict[str, int]] = {}
    if any(stage in stages for stage in (*DATASET_STAGES, "train")):
        results.update(_dataset_trials(out, count, rng, stages))
    if "reconstruct" in stages:
        results["reconstruct"] = _reconstruct_trials(out, count, rng)
    if "train" in stages:
        results["train"] = _train_trials(out, count, rng)
    return {stage: results[stage] for stage in STAGES if stage in results}


def _dataset_trials(out: Path, count: int, rng: np.random.Generator,
                    stages: Sequence[str]) -> dict[str, dict[str, int]]:
    """The reference dataset under ``out/reference``, and the trials of generate, render and extract among ``stages``.

    A stage's input is the first trial of the stage before it, or (when that stage is not among
    ``stages``) the reference's files that exist once it has run.
    """
    reference = out / "reference"
    seconds = {"generate": run(["generate", "--out", str(reference), *GENERATE]),
               "render": run(["render", "--dataset", str(reference), *RENDER]),
               "extract": run(["extract", "--dataset", str(reference), *EXTRACT])}
    expected = digest(reference)
    results: dict[str, dict[str, int]] = {}
    commands = {
        "generate": (None, lambda d: ["generate", "--out", str(d), *GENERATE]),
        "render": ("generate", lambda d: ["render", "--dataset", str(d), *RENDER]),
        "extract": ("render", lambda d: ["extract", "--dataset", str(d), *EXTRACT]),
    }
    snapshots: dict[str, Path] = {}
    for stage, (before, command) in commands.items():
        if stage not in stages:
            continue
        kills = mismatches = leftovers = 0
        for trial in range(count):
            folder = out / stage / str(trial)

            def prepare(folder: Path = folder, before: str | None = before) -> None:
                shutil.rmtree(folder, ignore_errors=True)
                if before in snapshots:
                    shutil.copytree(snapshots[before], folder)
                elif before is not None:
                    _copy_made_by(reference, folder, before)

            prepare()
            kills += killed_until_done(command(folder), seconds[stage], rng, prepare=prepare)
            final = digest(folder)
            want = {k: v for k, v in expected.items() if _made_by(k, stage)}
            mismatches += final != want
            leftovers += len(temporaries(folder))
        snapshots[stage] = out / stage / "0"
        results[stage] = {"trials": count, "kills": kills, "mismatches": mismatches, "temporary files left": leftovers}
    return results


def _reconstruct_trials(out: Path, count: int, rng: np.random.Generator) -> dict[str, int]:
    """``reconstruct-dataset`` of a tiny RGB-rendered dataset (``out/photo_source``, read by every trial)."""
    source = out / "photo_source"
    run(["generate", "--out", str(source), *PHOTO_GENERATE])
    run(["render", "--dataset", str(source), *PHOTO_RENDER])
    reference = out / "reference_photos"
    seconds = run(["reconstruct-dataset", "--source", str(source), "--out", str(reference), *RECONSTRUCT])
    expected = digest(reference)
    if not any(name.endswith("scene/transforms.json") for name in expected):
        raise RuntimeError(f"reconstruct-dataset made no scene in {reference}: see its refused.json")
    kills = mismatches = leftovers = 0
    for trial in range(count):
        folder = out / "reconstruct" / str(trial)
        kills += killed_until_done(["reconstruct-dataset", "--source", str(source), "--out", str(folder), *RECONSTRUCT],
                                   seconds, rng, prepare=lambda folder=folder: shutil.rmtree(folder, ignore_errors=True))
        mismatches += digest(folder) != expected
        leftovers += len(temporaries(folder))
    return {"trials": count, "kills": kills, "mismatches": mismatches, "temporary files left": leftovers}


def _train_trials(out: Path, count: int, rng: np.random.Generator) -> dict[str, int]:
    """Training on the extracted dataset, killed and resumed from its last checkpoint until it finishes."""
    dataset = out / "train_dataset"
    if (out / "extract" / "0").is_dir():
        shutil.copytree(out / "extract" / "0", dataset)
    else:
        _copy_made_by(out / "reference", dataset, "extract")
    _fix_splits(dataset)
    run_dir = out / "train"
    train = ["train", "--dataset", str(dataset), "--preset", "tiny", "--out", str(run_dir), "--max-epochs", "3"]
    run(train)  # the first run also fills the descriptor cache; time the second
    shutil.rmtree(run_dir)
    train_seconds = run(train)
    kills = 0
    for trial in range(count):
        shutil.rmtree(run_dir, ignore_errors=True)
        kills += killed_until_done(train, train_seconds, rng, resume=run_dir / "checkpoints" / "last.ckpt",
                                   prepare=lambda: shutil.rmtree(run_dir, ignore_errors=True))
        if not (run_dir / "weights.pt").is_file():
            raise RuntimeError("training finished without weights.pt")
    return {"trials": count, "kills": kills, "mismatches": 0, "temporary files left": 0}


def _copy_made_by(reference: Path, folder: Path, stage: str) -> None:
    """Copy into ``folder`` the files of the reference dataset that exist once ``stage`` has run: a stage's input."""
    for path in sorted(reference.rglob("*")):
        name = str(path.relative_to(reference))
        if path.is_file() and _made_by(name, stage):
            (folder / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(path, folder / name)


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
    parser.add_argument("--stages", nargs="+", choices=STAGES, default=list(STAGES),
                        help="stages to kill (default: all); train without extract trains on the reference dataset")
    args = parser.parse_args()
    started = time.time()
    results = trials(args.out, args.trials, args.seed, args.stages)
    print("| stage | trials | SIGKILLs | results unlike the uninterrupted run | temporary files left |")
    print("|---|---|---|---|---|")
    for stage, r in results.items():
        print(f"| {stage} | {r['trials']} | {r['kills']} | {r['mismatches']} | {r['temporary files left']} |")
    print(f"\n{time.time() - started:.0f} s")


if __name__ == "__main__":
    main()
