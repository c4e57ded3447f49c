# experiments/fair.yaml on the two tasks with hidden frictions, where hifi-mcts is slowest (every rollout of its
# search in pybullet, conditioned on the latents), at 4 contexts: what a shared 2-core machine finished in the time
# there was. The same planners, the same contexts for every planner; docs/comparisons.md has the tables.
name: fair-latent
description: >
  Equal-feedback comparison. Landing-point feedback: phyplan, dqn-landing, ppo-landing. Reward-only feedback:
  phyplan-reward, dqn, ppo. Model-based search in the fine simulator: hifi-mcts (PhyPlan's latent estimates),
  hifi-mcts-nominal. random as the floor. The same held-out contexts for every planner.
tasks: [slide, bridge]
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
contexts: 4
trials: 5
seeds: [0]
