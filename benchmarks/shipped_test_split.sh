#!/usr/bin/env bash
# Rebuild the held-out test split of the shipped model's training set and evaluate a model on it.
#
#   bash benchmarks/shipped_test_split.sh DATA_DIR [CHECKPOINT] [OUT]
#
# Generates the 1 250 corals of `coralmeter generate --count 1250 --seed 0` over the seven growth
# forms the generator had then (named: later forms come after them; meshes only, a few
# minutes), then renders (30 ring views, 512x384, no RGB) and extracts (depth, noise model on)
# only the 133 test corals, in a dataset folder of their own, DATA_DIR/test1250, whose meshes
# link to the full set's. Every step resumes: run it again after an interruption.
set -euo pipefail
data=${1:?give a data folder, e.g. /work/data}
checkpoint=${2:-}
out=${3:-$data/test1250_eval}
read -ra coralmeter <<< "${CORALMETER:-coralmeter}"
python=${PYTHON:-python}
workers=${WORKERS:-2}

"${coralmeter[@]}" generate --out "$data/train1250" --count 1250 --seed 0 \
    --morphologies branching corymbose tabular massive columnar foliose fan --workers "$workers"
"$python" - "$data/train1250" "$data/test1250" <<'PY'
import os, shutil, sys
from pathlib import Path
from coralmeter.io.dataset import Dataset

full, part = Dataset(sys.argv[1]), Dataset(sys.argv[2])
records = full.records("test")
for record in records:
    target = part.mesh_path(record.id)
    if not target.is_file():
        target.parent.mkdir(parents=True, exist_ok=True)
        os.link(full.mesh_path(record.id), target)
shutil.copyfile(full.json_path, part.json_path)
part.write_records(records)
print(f"{len(records)} test corals in {part.root}")
PY
"${coralmeter[@]}" render --dataset "$data/test1250" --width 512 --height 384 --no-rgb --workers "$workers"
"${coralmeter[@]}" extract --dataset "$data/test1250" --extractor depth --noise --workers "$workers"
if [ -n "$checkpoint" ]; then
    "${coralmeter[@]}" evaluate --dataset "$data/test1250" --checkpoint "$checkpoint" --out "$out"
else
    "${coralmeter[@]}" evaluate --dataset "$data/test1250" --out "$out"
fi
