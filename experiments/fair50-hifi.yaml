# The high-fidelity MCTS on the same seed and 50 contexts as experiments/fair50.yaml (every other planner):
# hifi-mcts plans on PhyPlan's latent estimates, hifi-mcts-nominal on the nominal values (on Launch and Bounce,
# without latents, the two are one planner and their rows must agree). A separate sweep so that it can run with
# its own workers beside fair50's; `python benchmarks/fairness.py tables DIR_FAIR50 DIR_HIFI` joins the two and
# keeps the contexts every planner finished. hifi-mcts searches with samples 10 (PhyPlan: 20; see
# phyplan/plugins/planners/hifi_mcts.py) to fit the machine.
name: fair50-hifi
description: >
  hifi-mcts (PhyPlan's search over pybullet, with PhyPlan's latent estimates) and hifi-mcts-nominal on the 50
  held-out contexts of the four tasks.
tasks: [launch, bounce, slide, bridge]
planners:
  - hifi-mcts
  - hifi-mcts-nominal
contexts: 50
trials: 5
seeds: [0]
