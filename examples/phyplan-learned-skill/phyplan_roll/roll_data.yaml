# The roll skill's training scene: a ball launched along a long table, whose friction (mu) and rolling
# friction (c) each rollout draws; the skill's inputs v0, mu and c name this action and these latents.
physics: {max_angular_speed: 1000}  # pybullet caps spin at 100 rad/s: 2 m/s for this ball
objects:
  - {name: floor, type: plane}
  - {name: table, type: box, size: [40, 4, 0.2], position: [0, 0, 0.1], fixed: true}
  - {name: ball, type: sphere, radius: 0.02, mass: 0.01, position: [-19, 0, 0.22], friction: 1.0}
piece: ball
actions:
  - {name: v0, object: ball, mode: vx, low: 0, high: 10, unit: m/s}
latents:
  - {name: mu, object: table, property: friction, low: 0, high: 1}
  - {name: c, object: table, property: rolling_friction, low: 0, high: 0.01}
landing: [floor]
