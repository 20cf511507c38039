"""Fuzz ``coralmeter predict`` over mutated scene folders.

A small valid scene (a rendered blob, 12 views with masks and depth) is copied and mutated —
bytes flipped or files truncated, deleted or swapped, JSON values replaced by odd ones,
masks and depth maps resized or filled with odd values — and measured with the shipped
model. Every case must end in a measurement (exit 0) or one line ``coralmeter: error: …``
(exit 2); anything else (a traceback) is counted and its last line printed.

    python benchmarks/fuzz_predict.py --cases 200 --out /work/data/fuzz
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import random
import shutil
import traceback
from pathlib import Path

import numpy as np
from PIL import Image

from coralmeter.cli import main as cli
from coralmeter.render import RenderConfig, render_scene

ODD = [0, -1, 1e308, -1e-308, float("nan"), "x", None, [], {}, [[1, 2], [3]], True, 2**63]


def _flip_bytes(scene: Path, rng: random.Random) -> str:
    path = rng.choice([p for p in scene.rglob("*") if p.is_file()])
    data = bytearray(path.read_bytes())
    for _ in range(rng.randint(1, 20)):
        data[rng.randrange(len(data))] = rng.randrange(256)
    path.write_bytes(bytes(data))
    return f"flip bytes of {path.name}"


def _truncate(scene: Path, rng: random.Random) -> str:
    path = rng.choice([p for p in scene.rglob("*") if p.is_file()])
    data = path.read_bytes()
    path.write_bytes(data[: rng.randrange(len(data) + 1)])
    return f"truncate {path.name}"


def _delete(scene: Path, rng: random.Random) -> str:
    path = rng.choice([p for p in scene.rglob("*") if p.is_file()])
    path.unlink()
    return f"delete {path.name}"


def _json_value(scene: Path, rng: random.Random) -> str:
    path = scene / "transforms.json"
    data = json.loads(path.read_text())
    frame = rng.choice(data["frames"])
    key = rng.choice(list(frame) + ["w", "h", "fl_x", "fl_y", "cx", "cy"])
    target = frame if key in frame else data
    target[key] = rng.choice(ODD)
    path.write_text(json.dumps(data))
    return f"transforms.json {key} = odd"


def _matrix_entry(scene: Path, rng: random.Random) -> str:
    path = scene / "transforms.json"
    data = json.loads(path.read_text())
    frame = rng.choice(data["frames"])
    row, column = rng.randrange(4), rng.randrange(4)
    frame["transform_matrix"][row][column] = rng.choice([0.0, 2.0, -1.0, 1e9, float("inf")])
    path.write_text(json.dumps(data))
    return "transform_matrix entry"


def _image_array(scene: Path, rng: random.Random) -> str:
    path = rng.choice(sorted((scene / "masks").glob("*.png")))
    height, width = rng.choice([(36, 48), (1, 1), (72, 96), (0, 0)]) if rng.random() < 0.5 else (36, 48)
    array = rng.choice([np.zeros, np.ones])((max(height, 1), max(width, 1)), dtype=np.uint8) * rng.choice([0, 1, 255])
    Image.fromarray(array).save(path)
    return f"mask {path.name} {width}x{height}"


def _depth_array(scene: Path, rng: random.Random) -> str:
    path = rng.choice(sorted((scene / "depth").glob("*.npy")))
    depth = np.load(path)
    choice = rng.randrange(4)
    if choice == 0:
        depth = depth[::2]
    elif choice == 1:
        depth[rng.randrange(depth.shape[0]), rng.randrange(depth.shape[1])] = rng.choice([np.nan, np.inf, -5.0])
    elif choice == 2:
        depth = np.zeros_like(depth)
    else:
        depth = depth.astype(np.float16)
    np.save(path, depth)
    return f"depth {path.name} kind {choice}"


MUTATIONS = [_flip_bytes, _truncate, _delete, _json_value, _matrix_entry, _image_array, _depth_array]


def fuzz(out: Path, cases: int, seed: int = 0) -> dict[str, int]:
    rng = random.Random(seed)
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    from shapes import lobed_blob

    lobed_blob(1).export(out / "blob.ply")
    render_scene(out / "blob.ply", out / "good", RenderConfig(width=48, height=36, views=12, no_rgb=True), seed=0)
    counts = {"cases": 0, "measured": 0, "clear errors": 0, "tracebacks": 0}
    for case in range(cases):
        scene = out / f"case_{case:04d}"
        shutil.copytree(out / "good", scene)
        what = []
        for _ in range(rng.randint(1, 3)):
            try:
                what.append(rng.choice(MUTATIONS)(scene, rng))
            except (OSError, ValueError, KeyError, IndexError, TypeError, AttributeError):
                pass  # an earlier mutation left nothing for this one to change
        stderr = io.StringIO()
        try:
            with contextlib.redirect_stderr(stderr), contextlib.redirect_stdout(io.StringIO()):
                status = cli(["predict", str(scene), "--max-dimension", "10cm", "--no-cache", "--json"])
        except Exception:  # noqa: BLE001 - counting what escapes is the point
            counts["tracebacks"] += 1
            print(f"case {case} ({'; '.join(what)}): {traceback.format_exc().strip().splitlines()[-1]}")
            status = None
        counts["cases"] += 1
        if status == 0:
            counts["measured"] += 1
        elif status == 2:
            lines = stderr.getvalue().strip().splitlines()
            if lines and lines[-1].startswith("coralmeter: error:"):
                counts["clear errors"] += 1
            else:
                counts["tracebacks"] += 1
                print(f"case {case} ({'; '.join(what)}): exit 2 without a one-line error")
        shutil.rmtree(scene)
    return counts


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cases", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    import sys

    sys.path.insert(0, str(Path(__file__).parents[1] / "tests"))
    print(fuzz(args.out, args.cases, args.seed))


if __name__ == "__main__":
    main()
