# The example encoder next to a built-in one, on a small generated dataset (4 users):
#   gesturebench run examples/gesturebench-example-encoder/suite.yaml --out runs/example
#   gesturebench report runs/example
name: example-encoder
dataset: {name: synthetic, root: auto, tasks: [Suturing], users: 4, trials: 1,
          min_seconds: 15, max_seconds: 20}
folds: [B, C]
seeds: [0]
head: {name: mstcn++, epochs: 10}
extract: {stride: 1}
experiments:
  - name: encoders
    protocol: within-task
    encoders:
      - colour-histogram
      - {name: clip-vit-b16, weights: random, preset: tiny}
