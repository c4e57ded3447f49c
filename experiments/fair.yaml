# Equal feedback, equal contexts: every planner on the same seeded contexts, each adaptive planner both on the
# scalar reward (the baselines' signal) and on the landing point (PhyPlan's signal), and the high-fidelity MCTS with
# and without PhyPlan's latent estimates. docs/comparisons.md has the tables (benchmarks/fairness.py makes them).
# 10 contexts (the earlier sweep); experiments/fair50.yaml and fair50-hifi.yaml run all 50.
name: fair
description: >
  Equal-feedback comparison. Landing-point feedback: phyplan, dqn-landing, ppo-landing. Reward-only feedback:
  phyplan-reward, dqn, ppo. Model-based search in the fine simulator: hifi-mcts (PhyPlan's latent estimates),
  hifi-mcts-nominal. random as the floor. The same held-out contexts for every planner.
tasks: [launch, bounce, slide, bridge]
planners:
  - phyplan
  - dqn-landing
  - ppo-landing
  - phyplan-reward
  - dqn
  - ppo
  - random
  - hifi-mcts
  - hifi-mcts-nominal
contexts: 10
trials: 5
seeds: [0]
