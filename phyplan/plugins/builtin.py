"""PhyPlan's built-in plugins, registered through the package's own ``phyplan`` entry point.

Targets are strings, so listing plugins imports neither torch nor pybullet.
"""

from typing import Any

from phyplan.core.hookspecs import PluginSpec, hookimpl

_TASKS = {
    "launch": "swing a pendulum into a ball so that it flies into a goal box",
    "slide": "swing a pendulum into a puck so that it slides onto a goal patch (hidden friction)",
    "bounce": "drop a ball onto a wedge so that it bounces into a goal box",
    "bridge": "strike a puck across a placed bridge and off the edge into the goal (hidden frictions)",
}


@hookimpl
def phyplan_tasks() -> list[PluginSpec]:
    return [PluginSpec(name, f"phyplan.plugins.tasks:{name}.yaml", summary) for name, summary in _TASKS.items()]


@hookimpl
def phyplan_simulators() -> list[PluginSpec]:
    return [
        PluginSpec(
            "pybullet",
            "phyplan.plugins.simulators.pybullet:PybulletSimulator",
            "fine simulator: pybullet, DIRECT mode, 240 Hz",
        ),
        PluginSpec(
            "pybullet-robot",
            "phyplan.plugins.simulators.pybullet.robot.simulator:RobotSimulator",
            "fine simulator with robot execution: the task's Franka Panda arms carry out each action",
            variant_of=("pybullet", "robot"),
        ),
        PluginSpec(
            "pybullet-perceived",
            "phyplan.plugins.simulators.pybullet.perceived:PerceivedSimulator",
            "pybullet, with every outcome's tracks as a tracking camera perceives them (skill data from perception)",
            variant_of=("pybullet", "perceived"),
        ),
        PluginSpec(
            "mujoco",
            "phyplan.plugins.simulators.mujoco:MujocoSimulator",
            "fine simulator: MuJoCo, the task's scene as MJCF, 1200 Hz substeps only near contacts",
        ),
        PluginSpec(
            "skills",
            "phyplan.plugins.simulators.skills_sim:SkillsSimulator",
            "coarse simulator: the task's skill chain of learned skills, batched",
        ),
    ]


_PHYPLAN = "phyplan.plugins.planners.phyplan_planner:PhyPlanPlanner"
_DQN = "phyplan.plugins.planners.dqn:DQNPlanner"
_PPO = "phyplan.plugins.planners.ppo:PPOPlanner"
_HIFI = "phyplan.plugins.planners.hifi_mcts:HifiMCTSPlanner"
_PLANNERS: dict[str, tuple[str, str, dict[str, Any]]] = {
    "random": ("phyplan.plugins.planners.random_planner:RandomPlanner", "uniform random actions within the bounds", {}),
    "llm": ("phyplan.plugins.planners.llm:LLMPlanner", "a language model asked in words (offline stub by default)", {}),
    "dqn": (_DQN, "a CNN scores (top-down image, action); GP discrepancy correction (PHYRE-style DQN)", {}),
    "dqn-noadapt": (_DQN, "dqn without the GP correction", {"adapt": False}),
    "dqn-landing": (_DQN, "dqn adapting on PhyPlan's signal: a GP of the real landing points", {"feedback": "landing"}),
    "ppo": (_PPO, "stable-baselines3 PPO policy; GP ranking of its samples after the first trial", {}),
    "ppo-noadapt": (_PPO, "ppo: the policy's mean action at every trial", {"adapt": False}),
    "ppo-landing": (
        _PPO,
        "ppo ranking its samples on PhyPlan's signal: a GP of the real landing points",
        {"feedback": "landing"},
    ),
    "phyplan": (_PHYPLAN, "MCTS over composed skill networks, GP adaptation, latent inference", {}),
    "phyplan-noadapt": (_PHYPLAN, "phyplan without the GP correction", {"adapt": False}),
    "phyplan-perception": (
        _PHYPLAN,
        "phyplan as the paper has it with perception: goal, piece and observed tracks seen through the task's camera,"
        " skills trained on tracks a camera perceived",
        {"perception": True},
    ),
    "phyplan-nolatent": (_PHYPLAN, "phyplan without latent-parameter inference", {"infer_latents": False}),
    "phyplan-nn": (_PHYPLAN, "phyplan with skills trained without physics (nn variant)", {"skills": "nn"}),
    "phyplan-paper": (
        _PHYPLAN,
        "phyplan as the paper has it: GP over the reward discrepancy, no local refinement",
        {"correct": "reward", "refine": 0.0},
    ),
    "phyplan-reward": (
        _PHYPLAN,
        "phyplan on the baselines' signal: the reward only (GP over the reward discrepancy, no latent inference)",
        {"correct": "reward", "infer_latents": False},
    ),
    "hifi-mcts": (
        _HIFI,
        "phyplan's search with every rollout in pybullet, conditioned on phyplan's latent estimates",
        {},
    ),
    "hifi-mcts-nominal": (_HIFI, "hifi-mcts with nominal latents (no inference)", {"infer_latents": False}),
}


@hookimpl
def phyplan_planners() -> list[PluginSpec]:
    return [PluginSpec(name, target, about, options) for name, (target, about, options) in _PLANNERS.items()]


_SKILLS = {
    "projectile": ("projectile:Projectile", "closed-form drag-free projectile (analytic)"),
    "swing": ("swing:Swing", "pendulum angle and angular velocity over time (PINN)"),
    "throw": ("throw:Throw", "projectile displacement and velocity over time (PINN)"),
    "slide": ("slide:Slide", "puck sliding distance and speed under friction (PINN; estimates mu)"),
    "hit": ("hit:Hit", "piece and bob speeds after the strike (the ideal impact law with a learned correction)"),
    "bounce": ("bounce:Bounce", "ball velocity after striking an incline (data + restitution prior)"),
}


@hookimpl
def phyplan_skills() -> list[PluginSpec]:
    return [PluginSpec(name, f"phyplan.plugins.skills.{target}", about) for name, (target, about) in _SKILLS.items()]


@hookimpl
def phyplan_perceptions() -> list[PluginSpec]:
    return [
        PluginSpec(
            "color",
            "phyplan.plugins.perception.color:ColorDetector",
            "classical: segment by the objects' declared colours, back-project the mask with the depth",
        )
    ]
