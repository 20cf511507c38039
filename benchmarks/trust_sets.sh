#!/usr/bin/env bash
# Build the datasets that calibrate and check σ on inputs unlike the training set.
#
#   bash benchmarks/trust_sets.sh DATA_DIR
#
# Needs DATA_DIR/train1250 and DATA_DIR/test1250 (benchmarks/shipped_test_split.sh) and, for
# the Infinigen sets, DATA_DIR/infinigen_eval (benchmarks/infinigen.py --seed 100) and
# DATA_DIR/inf_cal (`coralmeter generate --generator infinigen --seed 0`, factory seeds ≥ 10 000).
# Every set shares meshes with its source (links) and is rendered and extracted as the
# shipped model's training set was (512x384, no RGB, depth with the noise model), with the
# capture named in the set's folder:
#
#   calibration (fit):   ref_train (15 train corals a form: the reference descriptors)
#                        val_ring (the validation split), val_sphere, val_section80, val_ring8,
#                        val_ring4 (10 validation corals a form)
#                        inf_cal (Infinigen, factory seeds ≥ 10 000)
#                        val_carve (10 validation corals a form, carve clouds: a forced extractor)
#   evaluation (check):  test1250 (ring, as trained), test_sphere, test_section80, test_ring8,
#                        test_ring4 (10 test corals a form),
#                        inf_eval (Infinigen, factory seed 100), scans (the real scans:
#                        import-mesh --cap-base of SCANS, default ../shared/data/real_scans)
#
# PER_FORM (default 10) sets the corals a form of the capture sets. Every step resumes: run it
# again after an interruption.
default_workers=1
source "$(dirname "$0")/common.sh" "$@"
per_form=${PER_FORM:-10}

build() {  # build NAME SOURCE SPLIT PER_FORM [render options...]
    local name=$1 source=$2 split=$3 per_form=$4
    shift 4
    "$python" "$here/subset_dataset.py" "$data/$source" "$data/$name" --splits "$split" --per-form "$per_form"
    "${coralmeter[@]}" render --dataset "$data/$name" "${as_trained[@]}" "$@" --workers "$workers"
    "${coralmeter[@]}" extract --dataset "$data/$name" --extractor depth --noise --workers "$workers"
}

build val_ring train1250 val 1000
build ref_train train1250 train 15
build val_ring8 train1250 val "$per_form" --views 8
build val_ring4 train1250 val "$per_form" --views 4
build val_section80 train1250 val "$per_form" --layout section80
build val_sphere train1250 val "$per_form" --layout sphere
"$python" "$here/subset_dataset.py" "$data/train1250" "$data/val_carve" --splits val --per-form "$per_form"
"${coralmeter[@]}" render --dataset "$data/val_carve" "${as_trained[@]}" --workers "$workers"
"${coralmeter[@]}" extract --dataset "$data/val_carve" --extractor carve --workers "$workers"
build test_ring8 test1250 test "$per_form" --views 8
build test_ring4 test1250 test "$per_form" --views 4
build test_section80 test1250 test "$per_form" --layout section80
build test_sphere test1250 test "$per_form" --layout sphere

if [ -d "$data/infinigen_eval" ]; then
    shopt -s nullglob
    for mesh in "$data"/infinigen_eval/*.ply; do  # one at a time: a refused mesh does not stop the rest
        grep -q "^import_$(basename "$mesh" .ply)_" "$data/inf_eval/corals.csv" 2>/dev/null && continue
        "${coralmeter[@]}" import-mesh "$mesh" --dataset "$data/inf_eval" || echo "not imported: $mesh" >&2
    done
    if [ -d "$data/inf_eval" ]; then
        "${coralmeter[@]}" render --dataset "$data/inf_eval" "${as_trained[@]}" --workers "$workers"
        "${coralmeter[@]}" extract --dataset "$data/inf_eval" --extractor depth --noise --workers "$workers"
    fi
fi
if [ -f "$data/inf_cal/corals.csv" ]; then
    "${coralmeter[@]}" render --dataset "$data/inf_cal" "${as_trained[@]}" --workers "$workers"
    "${coralmeter[@]}" extract --dataset "$data/inf_cal" --extractor depth --noise --workers "$workers"
fi
scans=${SCANS:-$here/../../shared/data/real_scans}
if [ ! -f "$data/scans/corals.csv" ] && compgen -G "$scans/*.ply" > /dev/null; then
    "${coralmeter[@]}" import-mesh "$scans"/*.ply --dataset "$data/scans" --cap-base
fi
if [ -f "$data/scans/corals.csv" ]; then
    "${coralmeter[@]}" render --dataset "$data/scans" "${as_trained[@]}" --workers "$workers"
    "${coralmeter[@]}" extract --dataset "$data/scans" --extractor depth --noise --workers "$workers"
fi
