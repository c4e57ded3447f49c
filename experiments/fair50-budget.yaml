# The control for hifi-mcts's smaller budget: PhyPlan's search with hifi-mcts's settings (point belief over the
# latent estimates, samples 10) over the composed skills instead of pybullet, on the same seed and 50 contexts as
# experiments/fair50.yaml and fair50-hifi.yaml. Against hifi-mcts it differs in the search's model alone.
name: fair50-budget
description: >
  phyplan with hifi-mcts's belief and budget (belief point, samples 10), 50 held-out contexts of the four tasks.
tasks: [launch, bounce, slide, bridge]
planners:
  - {id: phyplan, name: phyplan-point10, options: {belief: point, samples: 10}}
contexts: 50
trials: 5
seeds: [0]
