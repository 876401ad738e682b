# The example head next to the built-in MS-TCN++ on the same features of a small generated
# dataset (4 users): the features are extracted once and serve both heads.
#   gesturebench run examples/gesturebench-example-head/suite.yaml --out runs/example-head
#   gesturebench report runs/example-head
name: example-head
dataset: {name: synthetic, root: auto, tasks: [Suturing], users: 4, trials: 1,
          min_seconds: 15, max_seconds: 20}
folds: [B, C]
seeds: [0]
head: {name: gru, hidden: 32, epochs: 30}
extract: {stride: 1}
experiments:
  - name: gru
    protocol: within-task
    encoders:
      - {name: clip-vit-b16, weights: random, preset: tiny, label: tiny-CLIP}
  - name: mstcn
    protocol: within-task
    head: {name: mstcn++, epochs: 10}  # this experiment's own head
    encoders:
      - {name: clip-vit-b16, weights: random, preset: tiny, label: tiny-CLIP}
