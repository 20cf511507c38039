#!/usr/bin/env bash
# Build the mixed training set of the generalising model (resumable: run it again after an
# interruption).
#
#   bash benchmarks/train_mix.sh DATA_DIR
#
# Needs DATA_DIR/train1250 (meshes: benchmarks/shipped_test_split.sh) and the validation sets
# of benchmarks/trust_sets.sh (val_ring, val_ring8, val_section80, val_sphere). The train split
# of train1250 is cut into 8 parts that share no coral (by place within each growth form),
# each rendered (512x384, no RGB) with another capture, then extracted as the shipped model's
# clouds are (depth, noise model):
#
#   mix0_ring30, mix1_ring30   ring of 30, as before
#   mix2_fov                   ring of 30, field of view 15-60° (was 22-40°)
#   mix3_far                   ring of 30, cameras 1.6x further (the colony small in frame)
#   mix4_ring8, mix5_ring16    rings of 8 and 16 views
#   mix6_section80             16 views in an 80° section (one side of the colony)
#   mix7_sphere                30 views on a sphere
#
# plus, when NEWFORMS=1, DATA_DIR/newforms: the procedural forms added in 0.7.0 (hollow tubes,
# deep meanders, upright plates, flattened blades, crusts), 50 of each, ring of 30 (their test
# split is held out). Everything is merged
# by links into DATA_DIR/mix (validation: the four val sets), and the cpu preset's descriptors
# are cached in 2 processes. With PRUNE_DEPTH=1 each part's depth maps are deleted once its
# clouds are extracted (a 30-view scene's are 24 MB; training reads only the clouds, masks and
# cameras): the parts then serve training only. PARTS (default "0 1 2 3 4 5 6 7") builds and
# merges only the parts it names (a smaller mix, e.g. the replay of a fine-tune).
source "$(dirname "$0")/common.sh" "$@"

parts=" ${PARTS:-0 1 2 3 4 5 6 7} "
part() {  # part K NAME [render options...]: only the parts PARTS names
    local k=$1 name=$2
    shift 2
    [[ $parts == *" $k "* ]] || return 0
    scene train1250 "$name" train "$k/8" "$@"
    prune "$data/$name"
}

part 0 mix0_ring30
part 1 mix1_ring30
part 4 mix4_ring8 --views 8
part 6 mix6_section80 --layout section80
part 7 mix7_sphere --layout sphere
part 5 mix5_ring16 --views 16
part 2 mix2_fov --fov-range-deg 15 60
part 3 mix3_far --margin 1.6

shopt -s nullglob
sources=()
for k in $parts; do sources+=("$data/mix${k}_"*); done
if [ "${NEWFORMS:-0}" = 1 ]; then
    "${coralmeter[@]}" generate --out "$data/newforms" --count "${NEWFORMS_COUNT:-250}" --seed 7000 \
        --morphologies tubular meandroid laminar palmate encrusting --workers "$workers"
    "${coralmeter[@]}" render --dataset "$data/newforms" "${as_trained[@]}" --workers "$workers"
    "${coralmeter[@]}" extract --dataset "$data/newforms" --extractor depth --noise --workers "$workers"
    sources+=("$data/newforms")
fi
"$python" "$here/merge_datasets.py" "$data/mix" "${sources[@]}" \
    "$data/val_ring:val" "$data/val_ring8:val" "$data/val_section80:val" "$data/val_sphere:val"
"$python" "$here/fill_descriptors.py" "$data/mix" --preset cpu --workers "$workers"
