# hifi-mcts on the tasks without hidden parameters, the same seed and 50 contexts as experiments/fair50.yaml.
# There hifi-mcts-nominal is the same planner (nothing to estimate), so it is not run twice; see fair50-hifi.yaml.
name: fair50-hifi-nolatent
description: hifi-mcts on the 50 held-out contexts of Launch and Bounce (no latents: its nominal variant is itself).
tasks: [launch, bounce]
planners:
  - hifi-mcts
contexts: 50
trials: 5
seeds: [0]
