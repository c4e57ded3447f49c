# The paper's comparison (Fig. 5 and Table III): PhyPlan against the baselines on the four tasks, on the same
# seeded contexts. hifi-mcts (every rollout in pybullet) is slow, so it runs on 5 contexts.
name: paper
description: >
  PhyPlan and its no-adaptation ablation against DQN, PPO (each with and without GP adaptation), the LLM planner
  (offline stub client), random actions and the high-fidelity MCTS, 50 held-out contexts per task, 5 real trials.
tasks: [launch, slide, bounce, bridge]
planners:
  - phyplan
  - phyplan-noadapt
  - dqn
  - dqn-noadapt
  - ppo
  - ppo-noadapt
  - llm
  - random
  - {id: hifi-mcts, contexts: 5}
contexts: 50
trials: 5
seeds: [0]
