# The high-fidelity MCTS on the same seed and 50 contexts as experiments/fair50.yaml (every other planner), both
# variants where they differ: on Slide and Bridge (hidden frictions) hifi-mcts plans on PhyPlan's latent
# estimates and hifi-mcts-nominal on the nominal values; on Launch and Bounce (no latents) the two are one planner,
# so hifi-mcts alone runs there (experiments/fair50-hifi-nolatent.yaml) and benchmarks/fairness.py shows its row
# for both. Tables: `python benchmarks/fairness.py tables DIR_FAIR50 DIR_HIFI DIR_HIFI_NOLATENT`.
# hifi-mcts searches with samples 10 (PhyPlan: 20; see phyplan/plugins/planners/hifi_mcts.py) to fit the machine.
name: fair50-hifi
description: >
  hifi-mcts (PhyPlan's search over pybullet, PhyPlan's latent estimates) and hifi-mcts-nominal on the 50 held-out
  contexts of the tasks with hidden parameters.
tasks: [slide, bridge]
planners:
  - hifi-mcts
  - hifi-mcts-nominal
contexts: 50
trials: 5
seeds: [0]
