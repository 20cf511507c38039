# Settings shared by the data-building scripts, sourced with the script's arguments:
#
#   source "$(dirname "$0")/common.sh" "$@"
#
# DATA_DIR is the first argument; CORALMETER (default: coralmeter) and PYTHON (default: python)
# name the commands, WORKERS the processes (default: the script's own). Renders are made as the
# shipped model's training scenes were (as_trained), by `scene`, and `captures` makes a set's six more
# captures of its train and val corals.
set -euo pipefail
data=${1:?give a data folder, e.g. /work/data}
read -ra coralmeter <<< "${CORALMETER:-coralmeter}"
python=${PYTHON:-python}
workers=${WORKERS:-${default_workers:-2}}
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
as_trained=(--width 512 --height 384 --no-rgb)
# the σ calibration sets of benchmarks/trust_sets.sh, as `calibrate --fit` takes them
calibration_sets=("$data/val_ring" "$data/val_ring8" "$data/val_ring4" "$data/val_section80" "$data/val_sphere"
    "$data/val_carve@carve")

scene() {  # scene SOURCE NAME SPLITS PART [render options...]
    local source=$1 name=$2 splits=$3 part=$4
    shift 4
    # shellcheck disable=SC2086
    "$python" "$here/subset_dataset.py" "$data/$source" "$data/$name" --splits $splits --per-form 100000 \
        --part "$part"
    "${coralmeter[@]}" render --dataset "$data/$name" "${as_trained[@]}" "$@" --workers "$workers"
    "${coralmeter[@]}" extract --dataset "$data/$name" --extractor depth --noise --workers "$workers"
}

captures() {  # captures SOURCE PREFIX: the ring of 30 of all its corals, then six more of train and val
    local source=$1 prefix=$2
    scene "$source" "${prefix}_r30" "train val test" 0/1
    scene "$source" "${prefix}_v0" "train val" 0/4 --views 8
    scene "$source" "${prefix}_v1" "train val" 1/4 --views 16
    scene "$source" "${prefix}_v2" "train val" 2/4 --layout section80
    scene "$source" "${prefix}_v3" "train val" 3/4 --layout sphere
    scene "$source" "${prefix}_w0" "train val" 0/1 --fov-range-deg 15 60
    scene "$source" "${prefix}_w1" "train val" 0/1 --margin 1.6
}

prune() {  # prune DATASET: delete the depth maps of corals whose depth cloud exists (PRUNE_DEPTH=1)
    [ "${PRUNE_DEPTH:-0}" = 1 ] || return 0
    local coral
    for coral in "$1"/corals/*/; do
        if [ -f "$coral/points/depth.npz" ] && [ -d "$coral/scene/depth" ]; then
            rm -rf "$coral/scene/depth"
        fi
    done
}
