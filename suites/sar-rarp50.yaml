# SAR-RARP50 (EndoVis 2022: 50 RARP suturing videos, 7 gestures and "other", 10 Hz labels on
# 60 fps video) with the paper's encoders: within-task on the official split, and zero-shot
# with the gesture subsets of the paper's RARP-45 table (the two datasets name the same
# gestures, so G1-G3 and G1-G6 mean the same on both).
#
#   export SARRARP50_ROOT=/data/SAR-RARP50     # the unpacked release: train1/ train2/ test/
#   gesturebench run suites/sar-rarp50.yaml --dry-run   # the plan; works without data or weights
#   gesturebench run suites/sar-rarp50.yaml
#
# Scored as the challenge scores it: every 10 Hz row (stride 6 at 60 fps: one feature per
# annotation row), all 8 classes ("other" is class G0: other: class), each test video on its
# own. The report's sar-rarp50 table gives per-video accuracy and F1@10 (mean ± std over the
# test videos) and the challenge's ranking figure sqrt(mean acc x mean F1@10).
# The paper's RARP-45 view instead (60 fps, "other" unlabeled and dropped): give the dataset
# other: unlabeled and extract stride: 1; the table then says the scoring is not the
# challenge's.
# For 5-fold CV on the 40 training videos instead of the official split, give the dataset
# cv_folds: 5 (folds cv1..cv5; the 10 test videos are then in no fold).
name: sar-rarp50
description: SAR-RARP50, the paper's encoders, within-task and zero-shot, real data and weights
dataset: {name: sar-rarp50, root: "${SARRARP50_ROOT}", other: class, unlabeled: drop}
folds: all                        # the official split (train1 + train2 train, test tests)
seeds: [0]
head: {name: mstcn++, epochs: 100, lr: 0.0005, batch_size: 1}
extract: {stride: 6, batch_size: 256, precision: auto}
device: auto

experiments:
  - name: sarrarp50-encoders
    protocol: within-task
    encoders:
      - {name: resnet3d, weights: kinetics400, tuning: supervised, temporal: repeat, label: 3DResNet}
      - {name: i3d-r50, weights: kinetics400, tuning: supervised, temporal: single, label: I3D}
      - {name: clip-vit-b16, weights: openai, feature: pre_proj, label: CLIP-ViT}
      - {name: clip-rn50, weights: openai, label: CLIP-ResNet50}
      - {name: bridge-prompt-rn50, weights: openai, epochs: 50, batch_size: 12, label: BP-ResNet50}
      - {name: bridge-prompt-vit-b16, weights: openai, feature: pre_proj, epochs: 50,
         batch_size: 12, label: BP-ViT}

  - name: sarrarp50-zero-shot
    protocol: zero-shot
    encoders: [{name: bridge-prompt-vit-b16, weights: openai, feature: pre_proj, epochs: 50,
                batch_size: 12, label: BP-ViT}]
    grid: {gestures: [G1-G3, G1-G6], label_text: [description, index]}
  - name: sarrarp50-all-gestures
    protocol: zero-shot
    encoders: [{name: bridge-prompt-vit-b16, weights: openai, feature: pre_proj, epochs: 50,
                batch_size: 12, label: BP-ViT}]
    grid: {gestures: [all]}
  - name: sarrarp50-no-gestures
    protocol: zero-shot
    encoders: [{name: clip-vit-b16, weights: openai, feature: pre_proj, label: CLIP-ViT}]
    grid: {gestures: [none]}
