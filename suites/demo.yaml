# The paper's structure, small: every protocol and axis of suites/paper.yaml on generated
# JIGSAWS-layout data, tiny random-weight encoders, two LOUO folds and a few epochs, so that it
# runs end to end on 2 CPU cores in about ten minutes. Its numbers are marked synthetic: they
# exercise every code path and show that encoders and tuning change something; they do not
# reproduce the paper.
#
# As in suites/paper.yaml, tuning pools every task on disk (`tuning_tasks: all`): the generator
# also writes Needle Passing (`extra_tasks`), which no experiment evaluates, and the gesture
# subsets are the code's keep_labels 6 and 11. The tiny towers tune with larger learning rates
# than the paper's (5e-6 would not move them in two epochs) and no warm-up, and the small head
# trains with lr 5e-3 (at the paper's 5e-4, ten epochs learn the task's gesture order and
# nothing of the features). The RARP-45 tables (2, 4, 7) need the RARP-45 layout, which this
# generator does not write; the protocols and axes they use are all exercised here.
#
#   gesturebench run suites/demo.yaml && gesturebench report runs/demo
name: demo
description: every code path of the paper suite, on synthetic data (numbers are synthetic)
dataset: {name: synthetic, root: auto, seed: 0, tasks: [Knot_Tying, Suturing],
          extra_tasks: [Needle_Passing], users: 5, trials: 2, min_seconds: 14,
          max_seconds: 22}
folds: [B, C]
seeds: [0]
head: {name: mstcn++, epochs: 10, lr: 0.005, num_f_maps: 16, num_layers_pg: 6,
       num_layers_r: 6, num_r: 2}
extract: {stride: 2, batch_size: 64}
device: auto

experiments:
  - name: table1-jigsaws-encoders
    table: "1"
    protocol: within-task
    options: {tuning_tasks: all}
    encoders:
      - {name: resnet3d, weights: random, preset: tiny, tuning: supervised, epochs: 1,
         lr: 0.01, temporal: repeat, label: 3DResNet}
      - {name: i3d-r50, weights: random, preset: tiny, tuning: supervised, epochs: 1,
         lr: 0.01, temporal: single, label: I3D}
      - {name: clip-vit-b16, weights: random, preset: tiny, label: CLIP-ViT}
      - {name: clip-rn50, weights: random, preset: tiny, label: CLIP-ResNet50}
      - {name: bridge-prompt-rn50, weights: random, preset: tiny, epochs: 2, batch_size: 8,
         lr: 1.0e-4, fusion_lr: 1.0e-3, warmup_epochs: 0, label: BP-ResNet50}
      - {name: bridge-prompt-vit-b16, weights: random, preset: tiny, epochs: 2, batch_size: 8,
         lr: 1.0e-4, fusion_lr: 1.0e-3, warmup_epochs: 0, label: BP-ViT}

  - name: table3-no-gestures
    table: "3"
    protocol: zero-shot
    encoders: [{name: clip-vit-b16, weights: random, preset: tiny, label: CLIP-ViT}]
    grid: {gestures: [none]}
    # two seeds: the head is fitted once per seed on the same (shared) features, and the
    # table averages the seeds within each fold before the mean ± std over folds
    seeds: [0, 1]
  - name: table3-gesture-subsets
    table: "3"
    protocol: zero-shot
    encoders: [{name: bridge-prompt-vit-b16, weights: random, preset: tiny, epochs: 2,
                batch_size: 8, lr: 1.0e-4, fusion_lr: 1.0e-3, warmup_epochs: 0, label: BP-ViT}]
    options: {tuning_tasks: all}
    grid: {keep_labels: [6, 11], label_text: [description, index]}
  - name: table3-all-gestures
    table: "3"
    protocol: zero-shot
    encoders: [{name: bridge-prompt-vit-b16, weights: random, preset: tiny, epochs: 2,
                batch_size: 8, lr: 1.0e-4, fusion_lr: 1.0e-3, warmup_epochs: 0, label: BP-ViT}]
    options: {tuning_tasks: all}
    grid: {gestures: [all]}
  - name: table3-cross-task
    table: "3"
    protocol: cross-task
    encoders: [{name: bridge-prompt-vit-b16, weights: random, preset: tiny, epochs: 2,
                batch_size: 8, lr: 1.0e-4, fusion_lr: 1.0e-3, warmup_epochs: 0, label: BP-ViT}]

  # Beyond the paper (suites/open-vocabulary.yaml, small): the encoder is tuned on the
  # 5-gesture subset as above, the head sees those gestures' labels only and names the others
  # by their label texts (text-match: no training), the tuned text tower embedding them. The
  # random tiny towers cannot match frames to texts, so these numbers check the code path;
  # the tests check text matching itself, on an encoder with a known image-to-text geometry.
  # Suturing only, one tuning epoch: it adds about a minute.
  - name: open-vocabulary
    table: open-vocabulary
    protocol: open-vocabulary
    tasks: [Suturing]
    head: {name: text-match}
    encoders:
      - {name: clip-vit-b16, weights: random, preset: tiny, feature: proj, label: CLIP-ViT}
      - {name: bridge-prompt-rn50, weights: random, preset: tiny, epochs: 1, batch_size: 8,
         lr: 1.0e-4, fusion_lr: 1.0e-3, warmup_epochs: 0, label: BP-ResNet50}
    options: {tuning_tasks: all}
    grid: {keep_labels: [6]}

  # Beyond the paper (suites/kinematics.yaml, small): the generator's robot kinematics as an
  # encoder (standardised on each fold's training users, a tune stage of its own) and joined
  # per frame with CLIP-ViT's features, whose extraction is table 1's (cached, not redone).
  - name: video-kinematics
    table: video-kinematics
    protocol: within-task
    tasks: [Suturing]
    encoders:
      - {name: jigsaws-kinematics, label: Kinematics}
      - {combine: [{name: clip-vit-b16, weights: random, preset: tiny},
                   {name: jigsaws-kinematics}], how: concat, label: CLIP-ViT+Kinematics}
