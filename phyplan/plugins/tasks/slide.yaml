# Slide: swing the pendulum into a puck so that it slides to a goal patch on the table.
name: slide
description: >
  A pendulum strikes a puck on a table whose friction is hidden and changes from context to context;
  the puck must come to rest on the goal patch marked on the table.
physics: {gravity: 9.8, timestep: 1/240, max_time: 4.0}
objects:
  - {name: floor, type: plane, height: 0.1, friction: 1.0, restitution: 0.0}
  - {name: table, type: box, size: [2.0, 2.0, 0.31], position: [-0.75, -0.75, 0.255], fixed: true,
     friction: 0.3, restitution: 0.0, color: [150, 110, 80]}
  # pybullet multiplies the frictions of the two bodies in contact: the puck carries 1.0, so the
  # table's value is the effective coefficient.
  # A large inertia keeps the puck from tipping, as in the reference (inertia 100).
  - {name: puck, type: cylinder, radius: 0.02, height: 0.01, mass: 0.0025, position: [0, 0, 0.415], inertia: [1, 1, 1],
     friction: 1.0, restitution: 1.0, color: [30, 90, 220]}
  - {name: pendulum, type: pendulum, pivot: [0.035, 0, 0.715], length: 0.3, bob_size: 0.03, bob_mass: 0.5,
     friction: 0.0, restitution: 1.0}
  - {name: goal, type: goal, size: [0.1, 0.1], z: 0.41, thickness: 0.002, collide: false}
# The bob's centre is level with the puck's, so it grazes the table top: they do not collide.
ignore_collisions: [[pendulum, table]]
piece: puck
goal: goal
actions:
  - {name: phi, object: pendulum, mode: yaw, pivot: [0, 0], low: 0, high: pi/2, unit: rad,
     description: "yaw of the swing plane; the puck leaves toward -(cos phi, sin phi)"}
  - {name: theta, object: pendulum, mode: release_angle, low: pi/12, high: pi/2, unit: rad,
     description: "release angle of the bob from the vertical"}
context:
  goal:
    polar: {origin: [0, 0], angle: [-pi, -pi/2], distance: [0.45, 1.6]}
latents:
  - {name: table_friction, object: table, property: friction, low: 0.15, high: 0.45,
     description: "sliding friction between the puck and the table"}
skills: [swing, hit, slide, throw]
scoring:
  landing_surfaces: [floor]
# The arm that swings the pendulum out: it stands beside the scene, on the far side from the goals.
robots:
  - {name: arm, position: [0.5, 0.5, 0.1], yaw: -3*pi/4}
# The RGB-D camera that perception (`phyplan-perception`) sees the scene through: straight above, every goal in view.
cameras:
  - {name: overhead, position: [-0.78, -0.8, 2.05], target: [-0.78, -0.8, 0.1],
     fov: 60, width: 320, height: 240, fps: 30, far: 3.0}
