# Equal feedback, equal contexts, all 50 held-out contexts (issue 15): every planner but the high-fidelity MCTS,
# each adaptive planner on both signals (the landing point, PhyPlan's; the reward only, the baselines'), random as
# the floor. experiments/fair50-hifi.yaml runs hifi-mcts and hifi-mcts-nominal on the same seed and contexts;
# `python benchmarks/fairness.py tables DIR DIR_HIFI` joins the two sweeps and keeps the contexts both finished.
# About 25 min with --workers 2 on a quiet 2-core machine.
name: fair50
description: >
  Equal-feedback comparison on 50 contexts. Landing-point feedback: phyplan, dqn-landing, ppo-landing. Reward-only
  feedback: phyplan-reward, dqn, ppo. random as the floor. The same held-out contexts for every planner.
tasks: [launch, bounce, slide, bridge]
planners:
  - phyplan
  - dqn-landing
  - ppo-landing
  - phyplan-reward
  - dqn
  - ppo
  - random
contexts: 50
trials: 5
seeds: [0]
