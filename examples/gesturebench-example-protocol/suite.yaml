# The example protocol on a small generated dataset (4 users), one of its own folds:
#   gesturebench run examples/gesturebench-example-protocol/suite.yaml --out runs/example-protocol
#   gesturebench report runs/example-protocol
name: example-protocol
dataset: {name: synthetic, root: auto, tasks: [Suturing], users: 4, trials: 1,
          min_seconds: 15, max_seconds: 20}
folds: [first-half]
seeds: [0]
head: {name: mstcn++, epochs: 10}
extract: {stride: 1}
experiments:
  - name: halves
    protocol: user-halves
    grid: {label_text: [description, index]}
    encoders:
      - {name: clip-vit-b16, weights: random, preset: tiny}
