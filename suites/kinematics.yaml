# Video, robot kinematics and both, side by side on JIGSAWS (Knot Tying, Suturing; LOUO), with
# the same MS-TCN++ head: the comparison the paper could not make with MA-TCN[C], which uses
# video and kinematics (van Amsterdam et al. 2022; quoted in the paper's Table 1: Suturing
# Acc 83.4, Edit 81.6, F1@10 87.7).
#
#   export JIGSAWS_ROOT=/data/JIGSAWS          # <Task>/video, transcriptions, kinematics
#   gesturebench run suites/kinematics.yaml --dry-run   # the plan; works without data or weights
#   gesturebench run suites/kinematics.yaml && gesturebench report runs/kinematics
#
# Kinematics are standardised per fold with the fold's training users' statistics (a tune
# stage of its own). A combined encoder extracts nothing of its own: each part's features are
# the single-encoder rows' cached ones, joined per frame.
#
# Literature row: MA-TCN[C]. Report layouts quote it in the paper's Table 1 (table: "1"),
# whose published layout keeps the paper's rows only; no mechanism yet adds a quoted row to
# another table, so this suite's table names the comparison and the row is named here.
name: kinematics
description: JIGSAWS LOUO, video vs kinematics vs video+kinematics (reference MA-TCN[C])
dataset: {name: jigsaws, root: "${JIGSAWS_ROOT}", tasks: [Knot_Tying, Suturing], capture: 1,
          unlabeled: drop}
folds: all                        # LOUO: users B-I
seeds: [0]
head: {name: mstcn++, epochs: 100, lr: 0.0005, batch_size: 1}
extract: {stride: 1, batch_size: 256, precision: auto}
device: auto

experiments:
  - name: video-kinematics
    table: video-kinematics-vs-MA-TCN[C]
    protocol: within-task
    encoders:
      - {name: clip-vit-b16, weights: openai, feature: pre_proj, label: CLIP-ViT}
      - {name: bridge-prompt-vit-b16, weights: openai, feature: pre_proj, epochs: 50,
         batch_size: 12, label: BP-ViT}
      - {name: jigsaws-kinematics, root: "${JIGSAWS_ROOT}", label: Kinematics}
      - {combine: [{name: clip-vit-b16, weights: openai, feature: pre_proj},
                   {name: jigsaws-kinematics, root: "${JIGSAWS_ROOT}"}],
         how: concat, label: CLIP-ViT+Kinematics}
      - {combine: [{name: bridge-prompt-vit-b16, weights: openai, feature: pre_proj, epochs: 50,
                    batch_size: 12},
                   {name: jigsaws-kinematics, root: "${JIGSAWS_ROOT}"}],
         how: concat, label: BP-ViT+Kinematics}
