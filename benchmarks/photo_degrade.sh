#!/usr/bin/env bash
# The 42's colonies photographed through a real camera's faults, reconstructed and extracted as
# photos.pt's clouds are (BENCHMARKS.md, "0.26.0").
#
#   bash benchmarks/photo_degrade.sh /work/data [VARIANTS...]
#
# VARIANTS (default: all seven of benchmarks/photo_degrade.py, clean first) spoil the photos of the
# first PER_FORM (default 3) colonies of each growth form of DATA/photo_eval2 (benchmarks/photo_eval.sh's
# held-out 42: reef floor, marker, 30 photos, texture) into DATA/pd_<variant>, which is reconstructed
# from the photos alone (full structure from motion, fast stereo, reconstruct's defaults) into
# DATA/pd_<variant>_rec and extracted. Then, for the table:
#
#   python benchmarks/generalisation.py --out DATA/gen_degrade --width --model photos=src/coralmeter/weights/photos.pt \
#       --sets clean=DATA/pd_clean_rec jpeg=DATA/pd_jpeg_rec …
#   python benchmarks/photo_resolution.py --compare clean=DATA/gen_degrade/photos/clean jpeg=DATA/gen_degrade/photos/jpeg …
#
# SOURCE (default photo_eval2) and PREFIX (default pd) name another photo-rendered set of DATA and
# the folders it goes to: SOURCE=photo_blurfit PREFIX=pb PER_FORM=4 (benchmarks/photo_blur.sh).
#
# Resumable: every step skips what it has written.
source "$(dirname "$0")/photo_common.sh" "$@"
shift
variants=("${@:-clean jpeg noise blur water exposure all}")
SOURCE=${SOURCE:-photo_eval2}
PREFIX=${PREFIX:-pd}
for variant in ${variants[*]}; do
    $PY benchmarks/photo_degrade.py "$DATA/$SOURCE" "$DATA/${PREFIX}_$variant" --variant "$variant" \
        --per-form "${PER_FORM:-3}"
    $CM reconstruct-dataset --source "$DATA/${PREFIX}_$variant" --out "$DATA/${PREFIX}_${variant}_rec" --stereo fast \
        --sfm-share 1.0 --workers 2
    $CM extract --dataset "$DATA/${PREFIX}_${variant}_rec" --extractor depth --workers 2
done
