#!/usr/bin/env bash
# The same colonies photographed at twice the benchmarks' resolution, and read at each size
# (BENCHMARKS.md, "0.25.0").
#
#   bash benchmarks/photo_resolution.sh /work/data [SETS...]
#
# SETS (default pu_check photo_cal) are datasets of DATA whose meshes are photographed again as
# benchmarks/photo_eval.sh photographs them (reef floor, ArUco marker, 30 photos, texture) but at
# 1024×768 instead of 512×384, into DATA/<set>_1024 (photo_cal: one colony of each growth form).
# Each is reconstructed from its photos alone (full structure from motion, fast stereo) and
# extracted as photos.pt's clouds are, as VARIANT says:
#
#   as_is    (default) the photos at their 1024 pixels (--max-image-size 1024 --colony-pixels 0):
#            how reconstruct read them before 0.25.0, into DATA/<set>_1024_rec
#   m512     scaled to 512 pixels (--max-image-size 512 --colony-pixels 0), into DATA/<set>_1024_m512
#   default  reconstruct's own defaults (scaled so that the colony spans --colony-pixels), into
#            DATA/<set>_1024_new
#   auto     a first pass at 1024 pixels (--max-image-size 1024), read again at the size at which the
#            colony spans --colony-pixels, into DATA/<set>_1024_auto
#   aa       not at 1024: at 512×384 as photo_eval.sh renders them but anti-aliased, into
#            DATA/<set>_aa and DATA/<set>_aa_rec (--colony-pixels 0)
#
# Resumable: every step skips what it has written. About 1.5 min a colony at 1024 on 2 idle cores.
source "$(dirname "$0")/photo_common.sh" "$@"
shift
sets=("${@:-pu_check photo_cal}")
variant=${VARIANT:-as_is}
case "$variant" in
    as_is) suffix=_1024_rec; read_as=(--max-image-size 1024 --colony-pixels 0) ;;
    m512) suffix=_1024_m512; read_as=(--max-image-size 512 --colony-pixels 0) ;;
    default) suffix=_1024_new; read_as=() ;;
    auto) suffix=_1024_auto; read_as=(--max-image-size 1024) ;;
    aa) suffix=_aa_rec; read_as=(--colony-pixels 0) ;;
    *) echo "VARIANT must be as_is, m512, default, auto or aa, not $variant" >&2; exit 2 ;;
esac
for set in ${sets[*]}; do
    per_form=100000
    [ "$set" = photo_cal ] && per_form=1
    if [ "$variant" = aa ]; then
        photos=$DATA/${set}_aa
        $PY benchmarks/subset_dataset.py "$DATA/$set" "$photos" --splits train val test --per-form $per_form
        $CM render --dataset "$photos" --width 512 --height 384 --texture 1 --light-intensity 0.1 --workers 2 \
            --background reef --marker 0.25
    else
        photos=$DATA/${set}_1024
        $PY benchmarks/subset_dataset.py "$DATA/$set" "$photos" --splits train val test --per-form $per_form
        $CM render --dataset "$photos" "${photo_like[@]}" --width 1024 --height 768 --background reef --marker 0.25
    fi
    $CM reconstruct-dataset --source "$photos" --out "$DATA/${set}$suffix" --stereo fast --sfm-share 1.0 \
        "${read_as[@]}" --workers 2
    $CM extract --dataset "$DATA/${set}$suffix" --extractor depth --workers 2
done
