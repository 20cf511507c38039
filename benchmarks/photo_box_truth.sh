#!/usr/bin/env bash
# The photo model measured, and taught, in its clouds' own units (BENCHMARKS.md, "0.32.0"): `predict` multiplies the
# model's answer by the cube (square) of the cloud's box in cm, but the model learns, and the benchmarks score it
# on, the truth in the mesh's box. benchmarks/cloud_box_truth.py puts a dataset's truth in its clouds' units.
#
#   bash benchmarks/photo_box_truth.sh DATA NAME=RENDERED:RECONSTRUCTED...
#
# Each NAME's held-out set (a rendered dataset and its photo-path reconstruction, extracted) becomes DATA/box_NAME.
# DATA/prs_train_rec (benchmarks/photo_restandardise.sh: 168 fresh colonies) becomes DATA/box_prs_train, and a
# fine-tune from default.pt on it, with photo_restandardise.sh's settings, DATA/run_prs_box; its twin on the mesh's
# truth is photo_restandardise.sh's DATA/run_prs_start (made here if missing). Both, and the shipped photos.pt, predict
# every set into DATA/gen_box (scored in the clouds' units) and DATA/gen_box_mesh (in the mesh's), and the two
# fine-tunes' errors are paired. Resumable. On 2 cores: each fine-tune ~5 min (descriptors cached), the predictions
# ~6 min.
source "$(dirname "$0")/photo_common.sh" "$@"
shift
[ $# -gt 0 ] || { echo "name the held-out sets: NAME=RENDERED:RECONSTRUCTED ..." >&2; exit 2; }
[ -f "$DATA/prs_train_rec/corals.csv" ] || { echo "no $DATA/prs_train_rec: run benchmarks/photo_restandardise.sh $DATA first" >&2; exit 2; }
[ -f "$DATA/box_prs_train/corals.csv" ] || $PY benchmarks/cloud_box_truth.py "$DATA/prs_train" "$DATA/prs_train_rec" \
    "$DATA/box_prs_train"
box_sets=()
mesh_sets=()
for spec in "$@"; do
    name=${spec%%=*}
    pair=${spec#*=}
    rendered=${pair%%:*}
    reconstructed=${pair#*:}
    [ -f "$DATA/box_$name/corals.csv" ] || $PY benchmarks/cloud_box_truth.py "$rendered" "$reconstructed" "$DATA/box_$name"
    box_sets+=("$name=$DATA/box_$name")
    mesh_sets+=("$name=$reconstructed")
done
finetune_from_default "$DATA/prs_train_rec" "$DATA/run_prs_start" 30
finetune_from_default "$DATA/box_prs_train" "$DATA/run_prs_box" 30
models=(mesh="$DATA/run_prs_start/weights.pt" box="$DATA/run_prs_box/weights.pt" shipped=src/coralmeter/weights/photos.pt)
$PY benchmarks/generalisation.py --out "$DATA/gen_box" --width --model "${models[@]}" --sets "${box_sets[@]}"
$PY benchmarks/generalisation.py --out "$DATA/gen_box_mesh" --width --model "${models[@]}" --sets "${mesh_sets[@]}"
for spec in "$@"; do
    name=${spec%%=*}
    echo "## $name, in the clouds' units"
    $PY benchmarks/photo_resolution.py --compare mesh="$DATA/gen_box/mesh/$name" box="$DATA/gen_box/box/$name"
    echo "## $name, in the mesh's units"
    $PY benchmarks/photo_resolution.py --compare mesh="$DATA/gen_box_mesh/mesh/$name" box="$DATA/gen_box_mesh/box/$name"
done
