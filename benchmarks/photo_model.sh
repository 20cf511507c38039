#!/usr/bin/env bash
# The shipped photo model (src/coralmeter/weights/photos.pt), rebuilt from nothing but the
# shipped model's training meshes: photo-like renders → the photo path → fine-tuning.
#
#   bash benchmarks/photo_model.sh /work/data [PER_FORM]
#
# Every step is resumable (it skips corals that already have its output). With PER_FORM=16
# (112 corals of the train and val splits) on 2 cores: render ~18 min, reconstruct ~35 min,
# extract ~3 min, fine-tune ~6 min. Needs /work/data/train1250 (benchmarks/shipped_test_split.sh
# generates it).
set -euo pipefail
DATA=${1:?give the data folder}
PER_FORM=${2:-16}
CM=${CM:-.venv/bin/coralmeter}
export PYVISTA_OFF_SCREEN=true

.venv/bin/python benchmarks/subset_dataset.py "$DATA/train1250" "$DATA/photo_train" --splits train val --per-form "$PER_FORM"
# Dimmer lights keep pale colonies' polyps from saturating; backgrounds drawn per coral (black, plain, reef floor).
$CM render --dataset "$DATA/photo_train" --width 512 --height 384 --texture 1 --background mixed \
    --light-intensity 0.1 --no-anti-aliasing --workers 2
# The photos of each render through reconstruct: true cameras for 80 %, full SfM for 20 %.
$CM reconstruct-dataset --source "$DATA/photo_train" --out "$DATA/photo_train_rec" --stereo fast --sfm-share 0.2 --workers 2
$CM extract --dataset "$DATA/photo_train_rec" --extractor depth --workers 2
# Fine-tuned from the rendered-depth model: ~100 photo-path colonies are too few to learn from scratch.
$CM train --dataset "$DATA/photo_train_rec" --preset cpu --init-weights src/coralmeter/weights/default.pt \
    --lr 0.0005 --t-max 20 --max-epochs 20 --patience 6 --out "$DATA/run_photos"
cp "$DATA/run_photos/weights.pt" src/coralmeter/weights/photos.pt
