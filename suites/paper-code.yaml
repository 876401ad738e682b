# Every table of suites/paper.yaml, run the way the paper's code (mx-ethan-rao/Robotic_Gesture_Tools)
# really ran it, where the paper's text says otherwise (README: "paper text vs paper code"):
#
# - starting weights (uncertain; two readings): the code's configs name ActionCLIP's
#   Kinetics-400 ViT-B/16 file (`weights: actionclip-k400`, $GESTUREBENCH_WEIGHTS/actionclip/
#   vit-b-16-32f.pt), and its train.py falls back to OpenAI CLIP, with only a printed line, when
#   that file is absent. Its RARP-45 configs combine `arch: RN50` with that same ViT file, which a
#   strict load rejects: the BP-RN50 rows the paper reports can only have run with the file
#   absent, i.e. from OpenAI CLIP -- so the ViT rows may have too. Tables 1 and 2 therefore run
#   both readings: CLIP-ViT / BP-ViT from ActionCLIP, and CLIP-ViT (OpenAI) / BP-ViT (OpenAI).
# - gesture texts: JIGSAWS' own G14 ("reaching for suture with right hand", the code's MS-TCN
#   mapping.txt; its Bridge-Prompt mapping stops at G10, so it has no G14 text of its own).
# - Bridge-Prompt: loss positives by label id (lead-in, gaps and tail one label, as the code's
#   SIL = 0), "the step is {}" without a full stop, colour jitter switched on once per clip with
#   new factors per frame (all defaults now), and the multi-scale crop on the whole frame
#   (`crop_area: frame`).
# - I3D input: 224 crops at native resolution (`crop: native`, the default).
# - head and scores: MS-TCN++ over the dataset's 15 JIGSAWS classes on every task, the last
#   segment ending at len - 1, and 0 where there is nothing to score (`scoring:` below).
# - baselines: the code's Inception I3D (`i3d-inception`, from rgb_imagenet.pt, BCE recipe) and
#   its 3D-ResNet-50 (`r3d-50`, from scratch, 16 classes with background), not pytorchvideo's R50s.
# - numerics: CLIP towers held in fp16, the optimiser step in fp32 then rounded back
#   (`numerics: fp16-weights`).
# - tuning users: the code's pool (`tuning_tasks: all`, as suites/paper.yaml) with its leak: only
#   the test user's videos of the evaluated task are left out (`tuning_users: paper`, on the
#   experiments and on each tuned encoder, which records it).
#
#   gesturebench run suites/paper-code.yaml --dry-run   # the plan and the weights files it reads
name: paper-code
description: Rao et al. — every table, as the paper's code ran it (real data and real weights)
dataset: {name: jigsaws, root: "${JIGSAWS_ROOT}", tasks: [Knot_Tying, Suturing], capture: 1,
          unlabeled: drop}
folds: all
seeds: [0]
head: {name: mstcn++, epochs: 100, lr: 0.0005, batch_size: 1}
extract: {stride: 1, batch_size: 256, precision: auto}
scoring: {classes: dataset, segment_end: last-frame, empty: 0}
device: auto

experiments:
  # Table 1: JIGSAWS Knot Tying and Suturing, within-task, per encoder.
  - name: table1-jigsaws-encoders
    table: "1"
    protocol: within-task
    options: {tuning_tasks: all, tuning_users: paper}
    encoders:
      - {name: r3d-50, weights: random, tuning: supervised, temporal: repeat,
         tuning_users: paper, label: 3DResNet}
      - {name: i3d-inception, weights: rgb-imagenet, tuning: supervised, temporal: single,
         tuning_users: paper, label: I3D}
      - {name: clip-vit-b16, weights: actionclip-k400, feature: pre_proj, label: CLIP-ViT}
      - {name: clip-rn50, weights: openai, label: CLIP-ResNet50}
      - {name: bridge-prompt-rn50, weights: openai, numerics: fp16-weights, epochs: 50,
         batch_size: 12, crop_area: frame, tuning_users: paper, label: BP-ResNet50}
      - {name: bridge-prompt-vit-b16, weights: actionclip-k400, numerics: fp16-weights,
         feature: pre_proj, epochs: 50, batch_size: 12, crop_area: frame, tuning_users: paper,
         label: BP-ViT}
      - {name: clip-vit-b16, weights: openai, feature: pre_proj, label: CLIP-ViT (OpenAI)}
      - {name: bridge-prompt-vit-b16, weights: openai, numerics: fp16-weights,
         feature: pre_proj, epochs: 50, batch_size: 12, crop_area: frame, tuning_users: paper,
         label: BP-ViT (OpenAI)}

  # Table 2: RARP-45, fixed split (the official test folder), per encoder.
  - name: table2-rarp45-encoders
    table: "2"
    protocol: within-task
    dataset: {name: rarp45, root: "${RARP45_ROOT}", unlabeled: drop}
    options: {tuning_tasks: all, tuning_users: paper}
    encoders:
      - {name: r3d-50, weights: random, tuning: supervised, temporal: repeat,
         tuning_users: paper, label: 3DResNet}
      - {name: i3d-inception, weights: rgb-imagenet, tuning: supervised, temporal: single,
         tuning_users: paper, label: I3D}
      - {name: clip-vit-b16, weights: actionclip-k400, feature: pre_proj, label: CLIP-ViT}
      - {name: clip-rn50, weights: openai, label: CLIP-ResNet50}
      - {name: bridge-prompt-vit-b16, weights: actionclip-k400, numerics: fp16-weights,
         feature: pre_proj, epochs: 50, batch_size: 12, crop_area: frame, tuning_users: paper,
         label: BP-ViT}
      - {name: clip-vit-b16, weights: openai, feature: pre_proj, label: CLIP-ViT (OpenAI)}
      - {name: bridge-prompt-vit-b16, weights: openai, numerics: fp16-weights,
         feature: pre_proj, epochs: 50, batch_size: 12, crop_area: frame, tuning_users: paper,
         label: BP-ViT (OpenAI)}

  # Table 3 (above the double line) and Table 5: JIGSAWS zero-shot.
  - name: table3-no-gestures
    table: "3"
    protocol: zero-shot
    encoders: [{name: clip-vit-b16, weights: actionclip-k400, feature: pre_proj,
                label: CLIP-ViT}]
    grid: {gestures: [none]}
  - name: table3-gesture-subsets
    table: "3"
    protocol: zero-shot
    encoders: [{name: bridge-prompt-vit-b16, weights: actionclip-k400, numerics: fp16-weights,
                feature: pre_proj, epochs: 50, batch_size: 12, crop_area: frame,
                tuning_users: paper, label: BP-ViT}]
    options: {tuning_tasks: all, tuning_users: paper}
    # the code's --keep_labels 6 and 11 (G1-G5, G1-G10), selected from every pooled task
    grid: {keep_labels: [6, 11], label_text: [description, index]}
  - name: table3-all-gestures
    table: "3"
    protocol: zero-shot
    encoders: [{name: bridge-prompt-vit-b16, weights: actionclip-k400, numerics: fp16-weights,
                feature: pre_proj, epochs: 50, batch_size: 12, crop_area: frame,
                tuning_users: paper, label: BP-ViT}]
    options: {tuning_tasks: all, tuning_users: paper}
    grid: {gestures: [all]}
  # Table 3 (below the double line): tuned on Knot Tying, head on Suturing, and vice versa.
  - name: table3-cross-task
    table: "3"
    protocol: cross-task
    encoders: [{name: bridge-prompt-vit-b16, weights: actionclip-k400, numerics: fp16-weights,
                feature: pre_proj, epochs: 50, batch_size: 12, crop_area: frame,
                tuning_users: paper, label: BP-ViT}]

  # Table 4 and Table 7: RARP-45 zero-shot, plus the untuned and all-gesture rows.
  - name: table4-rarp45-zero-shot
    table: "4"
    protocol: zero-shot
    dataset: {name: rarp45, root: "${RARP45_ROOT}", unlabeled: drop}
    encoders: [{name: bridge-prompt-vit-b16, weights: actionclip-k400, numerics: fp16-weights,
                feature: pre_proj, epochs: 50, batch_size: 12, crop_area: frame,
                tuning_users: paper, label: BP-ViT}]
    options: {tuning_tasks: all, tuning_users: paper}
    # the code's --keep_labels 3 and 6: label 0 is "Other", so 3 is Other, G1, G2
    grid: {keep_labels: [3, 6], label_text: [description, index]}
  - name: table4-rarp45-reference
    table: "4"
    protocol: zero-shot
    dataset: {name: rarp45, root: "${RARP45_ROOT}", unlabeled: drop}
    encoders: [{name: bridge-prompt-vit-b16, weights: actionclip-k400, numerics: fp16-weights,
                feature: pre_proj, epochs: 50, batch_size: 12, crop_area: frame,
                tuning_users: paper, label: BP-ViT}]
    options: {tuning_tasks: all, tuning_users: paper}
    grid: {gestures: [all]}
  - name: table4-rarp45-no-gestures
    table: "4"
    protocol: zero-shot
    dataset: {name: rarp45, root: "${RARP45_ROOT}", unlabeled: drop}
    encoders: [{name: clip-vit-b16, weights: actionclip-k400, feature: pre_proj,
                label: CLIP-ViT}]
    grid: {gestures: [none]}
