# The example dataset under a built-in encoder and head. Write its tiny data first:
#   python examples/gesturebench-example-dataset/tests/write_fixture.py /tmp/folders
#   export EXAMPLE_DATASET_ROOT=/tmp/folders
#   gesturebench run examples/gesturebench-example-dataset/suite.yaml --out runs/example-dataset
#   gesturebench report runs/example-dataset
name: example-dataset
dataset: {name: folders, root: "${EXAMPLE_DATASET_ROOT}"}
folds: all
seeds: [0]
head: {name: mstcn++, epochs: 10}
extract: {stride: 1}
experiments:
  - name: folders
    protocol: within-task
    encoders:
      - {name: clip-vit-b16, weights: random, preset: tiny, label: tiny-CLIP}
