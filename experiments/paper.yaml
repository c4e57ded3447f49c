# The paper's comparison (Fig. 5 and Table III): PhyPlan against the baselines on the four tasks, every planner on
# the same 50 seeded contexts. hifi-mcts (every rollout in pybullet, samples 10) is the slow one: 7-15 s an episode
# under load (Launch, Slide; Bridge about twice that), so run it with --workers (or the ray executor) and --resume.
# experiments/fair50.yaml + fair50-hifi.yaml are the same comparison without the no-adaptation ablations and the LLM.
name: paper
description: >
  PhyPlan and its no-adaptation ablation against DQN, PPO (each with and without GP adaptation), the LLM planner
  (offline stub client), random actions and the high-fidelity MCTS (with PhyPlan's latent estimates, and nominal),
  each adaptive planner on both feedback signals (landing point, reward only), 50 held-out contexts per task for
  every planner, 5 real trials.
tasks: [launch, slide, bounce, bridge]
planners:
  - phyplan
  - phyplan-noadapt
  - phyplan-reward      # equal feedback: PhyPlan on the baselines' signal, the reward only
  - dqn
  - dqn-noadapt
  - dqn-landing         # equal feedback: the baselines on PhyPlan's signal, the landing point
  - ppo
  - ppo-noadapt
  - ppo-landing
  - llm
  - random
  - hifi-mcts
  - hifi-mcts-nominal
contexts: 50
trials: 5
seeds: [0]
