# The experiment `stiffcast run configs/demo.yaml` gives a first look: E2a shortened to
# 3 strokes. `make demo` runs the whole bundled pipeline instead (see README).
extends: e2_constant_y.yaml
name: demo
description: "short sawing episode, equal constant stiffness"
duration: 10.0
task: {strokes: 3}
