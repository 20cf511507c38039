#!/usr/bin/env bash
# The real coral scans as a user's photos: each scan imported (its open base capped), rendered as
# photo_eval.sh renders its colonies (reef floor, ArUco marker of side 0.25 colony extents said to
# be 3 cm, 30 photos, texture), then through benchmarks/photos.py: photos only → predict, beside
# the rendered-depth path on the same renders. A source no model was trained on.
#
#   bash benchmarks/photo_scans.sh /work/data [SCANS_DIR]
#
# SCANS_DIR defaults to ../shared/data/real_scans (every *.ply in it). Writes DATA/photo_scans
# (the dataset) and DATA/photo_scans_bench (photos, scenes, results.csv). Resumable; about two
# minutes for the two scans on 2 cores. PHOTO_MODEL, when set, is the photo model to try.
source "$(dirname "$0")/photo_common.sh" "$@"
SCANS=${2:-$(dirname "$0")/../../shared/data/real_scans}
set_dir="$DATA/photo_scans"
compgen -G "$SCANS/*.ply" > /dev/null || { echo "no .ply scans in $SCANS" >&2; exit 2; }
[ -f "$set_dir/corals.csv" ] || $CM import-mesh "$SCANS"/*.ply --dataset "$set_dir" --cap-base
$CM render --dataset "$set_dir" "${photo_like[@]}" --background reef --marker 0.25
$PY benchmarks/photos.py "$set_dir" --out "$DATA/photo_scans_bench" --views 30 --stereo fast --workers 2 \
    ${PHOTO_MODEL:+--photo-model "$PHOTO_MODEL"}
