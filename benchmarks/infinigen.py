"""Infinigen corals through the repair: time, outcome and ground-truth checks per factory.

Spawns ``--per-factory`` corals of each factory in Infinigen's environment (``make
infinigen-env``) with factory seeds from ``--seed`` up (below 10 000: the evaluation range,
never used for training), repairs each, and prints a Markdown table: seconds per coral
(spawn + repair), faces before and after, how it was repaired or why it was refused, and the
repaired volume and area against the independent estimates (lines cast through the mesh;
the share of random points inside it). Repaired meshes are written to ``--out``; a mesh already
there (of a run that was stopped) is kept, not made again, while a refused coral is tried again.

    python benchmarks/infinigen.py --per-factory 1 --seed 100 --out /work/data/infinigen_eval --predict
"""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from coralmeter.errors import CoralmeterError
from coralmeter.generate.infinigen import FACTORIES, InfinigenGenerator
from coralmeter.io.atomic import write_json


def _one(job: tuple[str, int, str, bool]) -> dict:
    form, seed, out, predict = job
    started = time.perf_counter()
    row = {"form": form, "seed": seed}
    path = Path(out) / f"{form}_{seed}.ply"
    try:
        if path.is_file():  # made by an earlier run that did not finish: kept
            row.update(outcome="ok", method="kept from an earlier run", seconds=0.0)
            return row
        coral = InfinigenGenerator().generate_factory_seed(form, seed)
        partial = path.with_name(path.name + ".partial")  # a reader of --out never sees half a mesh
        coral.mesh.export(partial, file_type="ply")
        partial.replace(path)
        row.update(coral.params["repair"], outcome="ok")
        row["seconds"] = time.perf_counter() - started
        if predict:
            from coralmeter.predict import predict_scene
            from coralmeter.render import RenderConfig, render_scene

            scene = Path(out) / f"{form}_{seed}"
            render_scene(path, scene, RenderConfig(width=512, height=384, views=30, no_rgb=True), seed=seed)
            result, _ = predict_scene(scene)
            row.update(volume_pred=result.volume, area_pred=result.surface_area,
                       volume_std_pred=result.volume_std, area_std_pred=result.surface_area_std,
                       warnings=[w["code"] for w in result.warnings])
        return row
    except CoralmeterError as error:
        row.update(outcome="refused", reason=str(error))
    row["seconds"] = time.perf_counter() - started
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--per-factory", type=int, default=1)
    parser.add_argument("--seed", type=int, default=100, help="first factory seed (< 10 000: evaluation corals)")
    parser.add_argument("--factories", nargs="*", default=list(FACTORIES))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--predict", action="store_true",
                        help="also render each made coral (30 ring views, 512x384) and measure it with the shipped model")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    jobs = [(form, args.seed + k, str(args.out), args.predict) for form in args.factories for k in range(args.per_factory)]
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(_one, jobs))
    # a run of some factories replaces their rows of an earlier run's report, keeping the others
    report = args.out / "report.json"
    earlier = json.loads(report.read_text()) if report.is_file() else []
    done = {(r["form"], r["seed"]) for r in rows}
    write_json(report, [r for r in earlier if (r["form"], r["seed"]) not in done] + rows)
    print("| form | seed | s | faces in → out | outcome | volume (scanline, inside[, lines through the crossing surface]) "
          "| area (scanline) |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        if r["outcome"] == "ok" and "faces_in" not in r:
            print(f"| {r['form']} | {r['seed']} | | | {r['method']} | | |")
        elif r["outcome"] == "ok":
            union = "" if r.get("union_volume") is None else f", {r['union_volume']:.4f}"
            print(f"| {r['form']} | {r['seed']} | {r['seconds']:.0f} | {r['faces_in']:,} → {r['faces_out']:,} | "
                  f"{r['method']} | {r['volume_after']:.4f} ({r['scanline_volume']:.4f}, {r['inside_volume']:.4f}{union}) | "
                  f"{r['area_after']:.3f} ({r['scanline_area']:.3f}) |")
        else:
            print(f"| {r['form']} | {r['seed']} | {r['seconds']:.0f} | | refused: {r['reason'][:140]} | | |")
    if args.predict:
        print("\n| form | seed | volume truth → shipped model | area truth → shipped model | warnings |")
        print("|---|---|---|---|---|")
        for r in rows:
            if "volume_pred" in r:
                print(f"| {r['form']} | {r['seed']} | {r['volume_after']:.4f} → {r['volume_pred']:.4f} "
                      f"({100 * (r['volume_pred'] / r['volume_after'] - 1):+.0f} %) | {r['area_after']:.3f} → "
                      f"{r['area_pred']:.3f} ({100 * (r['area_pred'] / r['area_after'] - 1):+.0f} %) | "
                      f"{' '.join(c for c in r['warnings'] if c != 'scale_unknown')} |")
    made = sum(r["outcome"] == "ok" for r in rows)
    print(f"\n{made} of {len(rows)} corals made closed volumes; {sum(r['seconds'] for r in rows) / len(rows):.0f} s a coral "
          f"in one worker, {args.workers} workers")


if __name__ == "__main__":
    main()
