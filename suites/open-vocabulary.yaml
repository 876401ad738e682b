# Beyond the paper: open-vocabulary gesture recognition, with no labels for the unseen gestures.
#
# The paper's zero-shot (Tables 3-5, 7) is zero-shot for the encoder only: its MS-TCN++ head
# is trained with every gesture's labels. Here (protocol open-vocabulary) the encoder is tuned
# on the paper's gesture subsets exactly as in zero-shot (the same tune stages), and then no
# trained part sees a label outside the subset: the head's fit treats those labels as
# unlabeled. The test folds are scored on every gesture, per unseen gesture as in Tables 5
# and 7. Heads, side by side on the same folds and features:
#
# - text-match: each frame is the gesture whose label text is most similar (trained on
#   nothing; a Viterbi duration prior from the training users' seen segments);
# - gzsl: MS-TCN++ trained on the seen gestures, the unseen ones added by text similarity
#   (calibrated stacking, its constant chosen on a held-out training user with the seen
#   gestures split into pseudo-seen and pseudo-unseen ones);
# - mstcn++ under zero-shot: the paper's supervised head, every gesture's labels.
#
# Text matching needs frame features in the texts' space, so every encoder here gives
# `feature: proj` (512-D), the supervised rows too (one tuning serves all three heads; the
# paper's own rows, 768-D pre-projection features, are quoted beside them in the report).
# Subsets are the code's keep_labels, as in suites/paper.yaml: JIGSAWS 6 and 11 ("5 gestures",
# G1-G5; "10 gestures", G1-G10), RARP-45 3 and 6 (Other, G1-G2; Other, G1-G5). Label texts are
# the gesture descriptions; add `label_text: [description, index]` to a grid for the index
# ablation.
#
#   gesturebench run suites/open-vocabulary.yaml --dry-run   # the plan; needs no data
#   gesturebench run suites/open-vocabulary.yaml && gesturebench report runs/open-vocabulary
name: open-vocabulary
description: text matching names gestures no trained part saw labelled, beside the paper's head
dataset: {name: jigsaws, root: "${JIGSAWS_ROOT}", tasks: [Knot_Tying, Suturing], capture: 1,
          unlabeled: drop}
folds: all
seeds: [0]
head: {name: mstcn++, epochs: 100, lr: 0.0005, batch_size: 1}
extract: {stride: 1, batch_size: 256, precision: auto}
device: auto

experiments:
  # ---- JIGSAWS: 5 and 10 gestures, tuning pooled over every task (Needle Passing too) ------
  - name: jigsaws-text-match
    table: open-vocabulary
    protocol: open-vocabulary
    head: {name: text-match, decode: viterbi}
    encoders:
      - &clip {name: clip-vit-b16, weights: openai, feature: proj, label: CLIP-ViT}
      - &bp {name: bridge-prompt-vit-b16, weights: openai, feature: proj, epochs: 50,
             batch_size: 12, label: BP-ViT}
    # JIGSAWS gives G14 G1's text ("reaching for needle with right hand", as the paper's
    # Table 6 prints it): text matching cannot tell them apart, so Knot Tying's G14 is never
    # predicted by text. Allowed here, said in a warning, and visible in its per-gesture row.
    options: &ov {tuning_tasks: all, tuning_users: fold, shared_texts: allow}
    grid: &jigsaws {keep_labels: [6, 11]}
  # the decoders compared (no training: they share the features and texts above)
  - name: jigsaws-text-match-argmax
    table: open-vocabulary
    protocol: open-vocabulary
    head: {name: text-match, decode: argmax}
    encoders: [*clip, *bp]
    options: *ov
    grid: *jigsaws
  - name: jigsaws-text-match-smooth
    table: open-vocabulary
    protocol: open-vocabulary
    head: {name: text-match, decode: smooth}
    encoders: [*clip, *bp]
    options: *ov
    grid: *jigsaws
  - name: jigsaws-gzsl
    table: open-vocabulary
    protocol: open-vocabulary
    head: &gzsl {name: gzsl, seen_head: {name: mstcn++, epochs: 100, lr: 0.0005, batch_size: 1}}
    encoders: [*clip, *bp]
    options: *ov
    grid: *jigsaws
  - name: jigsaws-supervised
    table: open-vocabulary
    protocol: zero-shot  # the paper's head: MS-TCN++ with every gesture's labels
    encoders: [*clip, *bp]
    options: &pools {tuning_tasks: all, tuning_users: fold}
    grid: *jigsaws

  # ---- RARP-45 (the official split): 3 and 6 gestures -------------------------------------
  - name: rarp45-text-match
    table: open-vocabulary
    protocol: open-vocabulary
    dataset: &rarp {name: rarp45, root: "${RARP45_ROOT}", unlabeled: drop}
    head: {name: text-match, decode: viterbi}
    encoders: [*clip, *bp]
    options: *pools
    grid: &rarp_subsets {keep_labels: [3, 6]}
  - name: rarp45-gzsl
    table: open-vocabulary
    protocol: open-vocabulary
    dataset: *rarp
    head: *gzsl
    encoders: [*clip, *bp]
    options: *pools
    grid: *rarp_subsets
  - name: rarp45-supervised
    table: open-vocabulary
    protocol: zero-shot
    dataset: *rarp
    encoders: [*clip, *bp]
    options: *pools
    grid: *rarp_subsets
