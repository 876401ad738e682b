# Every experiment of Rao et al., "Zero-shot Prompt-based Video Encoder for Surgical Gesture
# Recognition", with the paper's hyper-parameters. Tables are numbered as in the compiled paper.
#
#   export JIGSAWS_ROOT=/data/JIGSAWS RARP45_ROOT=/data/RARP-45
#   gesturebench run suites/paper.yaml --dry-run     # the plan; works without data or weights
#   gesturebench run suites/paper.yaml --executor slurm --executor-option partition=gpu
#
# It follows the paper's text where the text is explicit and its code where the text is
# silent, but for three places where it follows the code although the text says otherwise
# (each one named again where it is used): Needle Passing is in the tuning pools, which the
# text omits "due to data quality"; RARP-45's subsets are the code's keep_labels 3 and 6, where
# the text says gestures 1-3 and 1-6; and the I3D / 3D-ResNet baselines are pytorchvideo's
# Kinetics R50 networks, where the text cites Carreira's Inception I3D and Hara's 3D-ResNet
# (suites/paper-code.yaml runs those, `i3d-inception` and `r3d-50`). Tuning pools are the
# code's (`tuning_tasks: all`: every task on disk, Needle Passing
# included, although only Knot Tying and Suturing are evaluated), but leak-free
# (`tuning_users: fold`: no video of a fold's test user, of any task, is tuned on);
# suites/paper-code.yaml runs the code's leak (`tuning_users: paper`) for comparison. The
# supervised I3D / 3D-ResNet baselines are fine-tuned per fold, on training users only.
# Gesture subsets are the code's `keep_labels: K` (label numbers below K; label 0 is the
# unlabeled frames), which each dataset maps onto its gestures.
name: paper
description: Rao et al. — every table, real data and real weights
dataset: {name: jigsaws, root: "${JIGSAWS_ROOT}", tasks: [Knot_Tying, Suturing], capture: 1,
          unlabeled: drop}
folds: all                        # LOUO: users B–I for JIGSAWS; the fixed split for RARP-45
seeds: [0]
head: {name: mstcn++, epochs: 100, lr: 0.0005, batch_size: 1}
extract: {stride: 1, batch_size: 256, precision: auto}
device: auto

experiments:
  # Table 1: JIGSAWS Knot Tying and Suturing, within-task, per encoder.
  - name: table1-jigsaws-encoders
    table: "1"
    protocol: within-task
    options: {tuning_tasks: all, tuning_users: fold}
    encoders:
      - {name: resnet3d, weights: kinetics400, tuning: supervised, temporal: repeat, label: 3DResNet}
      - {name: i3d-r50, weights: kinetics400, tuning: supervised, temporal: single, label: I3D}
      - {name: clip-vit-b16, weights: openai, feature: pre_proj, label: CLIP-ViT}
      - {name: clip-rn50, weights: openai, label: CLIP-ResNet50}
      - {name: bridge-prompt-rn50, weights: openai, epochs: 50, batch_size: 12, label: BP-ResNet50}
      - {name: bridge-prompt-vit-b16, weights: openai, feature: pre_proj, epochs: 50,
         batch_size: 12, label: BP-ViT}

  # Table 2: RARP-45, fixed split (the official test folder), per encoder.
  - name: table2-rarp45-encoders
    table: "2"
    protocol: within-task
    dataset: {name: rarp45, root: "${RARP45_ROOT}", unlabeled: drop}
    options: {tuning_tasks: all, tuning_users: fold}
    encoders:
      - {name: resnet3d, weights: kinetics400, tuning: supervised, temporal: repeat, label: 3DResNet}
      - {name: i3d-r50, weights: kinetics400, tuning: supervised, temporal: single, label: I3D}
      - {name: clip-vit-b16, weights: openai, feature: pre_proj, label: CLIP-ViT}
      - {name: clip-rn50, weights: openai, label: CLIP-ResNet50}
      - {name: bridge-prompt-vit-b16, weights: openai, feature: pre_proj, epochs: 50,
         batch_size: 12, label: BP-ViT}

  # Table 3 (above the double line) and Table 5: JIGSAWS zero-shot. "No gestures" is the
  # untuned image tower: the same extraction as Table 1's CLIP-ViT. The subsets are the code's
  # keep_labels 6 (G1-G5, "5 gestures") and 11 (G1-G10, "10 gestures"), with descriptions or
  # "Gesture k" indices; their frames come from every pooled task, so Knot Tying's encoders
  # see Suturing's and Needle Passing's G2-G10 (Knot Tying itself has G1 and G11-G15 only).
  - name: table3-no-gestures
    table: "3"
    protocol: zero-shot
    encoders: [{name: clip-vit-b16, weights: openai, feature: pre_proj, label: CLIP-ViT}]
    grid: {gestures: [none]}
  - name: table3-gesture-subsets
    table: "3"
    protocol: zero-shot
    encoders: [{name: bridge-prompt-vit-b16, weights: openai, feature: pre_proj, epochs: 50,
                batch_size: 12, label: BP-ViT}]
    options: {tuning_tasks: all, tuning_users: fold}
    grid: {keep_labels: [6, 11], label_text: [description, index]}
  - name: table3-all-gestures
    table: "3"
    protocol: zero-shot
    encoders: [{name: bridge-prompt-vit-b16, weights: openai, feature: pre_proj, epochs: 50,
                batch_size: 12, label: BP-ViT}]
    options: {tuning_tasks: all, tuning_users: fold}
    grid: {gestures: [all]}
  # Table 3 (below the double line): tuned on Knot Tying, head on Suturing, and vice versa;
  # the encoder sees the source task only (fold users).
  - name: table3-cross-task
    table: "3"
    protocol: cross-task
    encoders: [{name: bridge-prompt-vit-b16, weights: openai, feature: pre_proj, epochs: 50,
                batch_size: 12, label: BP-ViT}]

  # Table 4 and Table 7: RARP-45 zero-shot (descriptions and indices), plus the untuned and
  # all-gesture rows that Table 7 lists. The paper's "3 gestures" and "6 gestures" are
  # ambiguous: its text says "gestures 1-3" and "1-6", but its code (rarp_45_preprocess.py,
  # --keep_labels, default 3) keeps label numbers below K, and RARP-45's label 0 is "Other":
  # keep_labels 3 is Other, G1 and G2; 6 is Other and G1-G5. This suite follows the code; write
  # `gestures: [G1-G3, G1-G6]` for the text's reading.
  - name: table4-rarp45-zero-shot
    table: "4"
    protocol: zero-shot
    dataset: {name: rarp45, root: "${RARP45_ROOT}", unlabeled: drop}
    encoders: [{name: bridge-prompt-vit-b16, weights: openai, feature: pre_proj, epochs: 50,
                batch_size: 12, label: BP-ViT}]
    options: {tuning_tasks: all, tuning_users: fold}
    grid: {keep_labels: [3, 6], label_text: [description, index]}
  - name: table4-rarp45-reference
    table: "4"
    protocol: zero-shot
    dataset: {name: rarp45, root: "${RARP45_ROOT}", unlabeled: drop}
    encoders: [{name: bridge-prompt-vit-b16, weights: openai, feature: pre_proj, epochs: 50,
                batch_size: 12, label: BP-ViT}]
    options: {tuning_tasks: all, tuning_users: fold}
    grid: {gestures: [all]}
  - name: table4-rarp45-no-gestures
    table: "4"
    protocol: zero-shot
    dataset: {name: rarp45, root: "${RARP45_ROOT}", unlabeled: drop}
    encoders: [{name: clip-vit-b16, weights: openai, feature: pre_proj, label: CLIP-ViT}]
    grid: {gestures: [none]}
