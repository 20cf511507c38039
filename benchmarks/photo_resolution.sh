#!/usr/bin/env bash
# The same colonies photographed at twice the benchmarks' resolution: do thin colonies' photo
# clouds thin with the pixels? (BENCHMARKS.md, "0.25.0")
#
#   bash benchmarks/photo_resolution.sh /work/data [SETS...]
#
# SETS (default pu_check photo_cal pu_fit) are datasets of DATA whose meshes are photographed
# again as benchmarks/photo_eval.sh photographs them (reef floor, ArUco marker, 30 photos,
# texture) but at 1024×768 instead of 512×384: the size a user's photos are scaled to
# (reconstruct --max-image-size 1024). Each goes to DATA/<set>_1024 (photo_cal: one colony of
# each growth form), is reconstructed from its photos alone (full structure from motion, fast
# stereo) into DATA/<set>_1024_rec and extracted as photos.pt's clouds are. STEREO=default
# reconstructs with full-resolution stereo instead, into DATA/<set>_1024_rec_default. Resumable:
# every step skips what it has written. About 1.5 min a colony on 2 cores (fast stereo).
source "$(dirname "$0")/photo_common.sh" "$@"
shift
sets=("${@:-pu_check photo_cal pu_fit}")
stereo=${STEREO:-fast}
suffix=_rec
[ "$stereo" = fast ] || suffix=_rec_$stereo
for set in ${sets[*]}; do
    per_form=100000
    [ "$set" = photo_cal ] && per_form=1
    $PY benchmarks/subset_dataset.py "$DATA/$set" "$DATA/${set}_1024" --splits train val test --per-form $per_form
    $CM render --dataset "$DATA/${set}_1024" "${photo_like[@]}" --width 1024 --height 768 --background reef --marker 0.25
    $CM reconstruct-dataset --source "$DATA/${set}_1024" --out "$DATA/${set}_1024$suffix" --stereo "$stereo" --sfm-share 1.0 \
        --workers 2
    $CM extract --dataset "$DATA/${set}_1024$suffix" --extractor depth --workers 2
done
