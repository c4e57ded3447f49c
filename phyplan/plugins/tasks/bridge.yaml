# Bridge: swing the pendulum into a puck on a round table, across a bridge the robot places, and off
# the edge into the goal on the floor.
name: bridge
description: >
  A pendulum strikes a puck on a round table. Without the bridge the puck falls off the table edge at
  r = 0.25 m; a bridge placed in its path carries it to r = 0.5 m before it falls. Table and bridge
  frictions are hidden and change from context to context.
physics: {gravity: 9.8, timestep: 1/240, max_time: 4.0}
objects:
  - {name: floor, type: plane, height: 0.1, friction: 0.2, restitution: 1.0}
  - {name: round_table, type: cylinder, radius: 0.25, height: 0.05, position: [0, 0, 0.394], fixed: true,
     friction: 0.2, restitution: 0.0, color: [150, 110, 80]}
  # The plank's top is flush with the table top (0.419), so the puck slides on without a step.
  - {name: bridge, type: box, size: [0.25, 0.125, 0.05], position: [-0.375, 0, 0.394], fixed: true,
     friction: 0.2, restitution: 0.0, color: [120, 90, 60]}
  # A large inertia keeps the puck from tipping when the bob strikes it (as on Slide): without it the puck hopped
  # 1-3 cm off the table above ~1 m/s, an artefact of the thin cylinder's contact, not the task's physics.
  - {name: puck, type: cylinder, radius: 0.02, height: 0.01, mass: 0.0025, position: [0, 0, 0.424], inertia: [1, 1, 1],
     friction: 1.0, restitution: 1.0, color: [30, 90, 220]}
  - {name: pendulum, type: pendulum, pivot: [0.035, 0, 0.724], length: 0.3, bob_size: 0.03, bob_mass: 0.5,
     friction: 0.0, restitution: 1.0}
  - {name: goal, type: goal, size: [0.1, 0.1], z: 0.1, thickness: 0.01}
# The bob's centre is level with the puck's, so it grazes the table top: they do not collide.
ignore_collisions: [[pendulum, round_table], [pendulum, bridge]]
piece: puck
goal: goal
actions:
  - {name: phi, object: pendulum, mode: yaw, pivot: [0, 0], low: 0, high: pi/2, unit: rad,
     description: "yaw of the swing plane; the puck leaves toward -(cos phi, sin phi)"}
  - {name: theta, object: pendulum, mode: release_angle, low: pi/12, high: pi/2, unit: rad,
     description: "release angle of the bob from the vertical"}
  - {name: beta, object: bridge, mode: yaw, pivot: [0, 0], low: 0, high: pi/2, unit: rad,
     description: "bridge yaw; the plank spans r = 0.25..0.5 along -(cos beta, sin beta)"}
context:
  goal:
    polar: {origin: [0, 0], angle: [-pi, -pi/2], distance: [0.5, 1.5]}
latents:
  - {name: table_friction, object: round_table, property: friction, low: 0.15, high: 0.45,
     description: "sliding friction between the puck and the round table"}
  - {name: bridge_friction, object: bridge, property: friction, low: 0.15, high: 0.45,
     description: "sliding friction between the puck and the bridge plank"}
skills: [swing, hit, slide, throw]
scoring:
  landing_surfaces: [floor, goal]
# One arm swings the pendulum out, a second one on a 0.15 m stand places the bridge; both stand clear
# of the puck's paths toward -(cos phi, sin phi).
robots:
  - {name: arm, position: [0.5, 0.5, 0.1], yaw: -3*pi/4}
  - {name: bridge_arm, position: [-0.45, 0.25, 0.25], yaw: -0.507}
# The RGB-D camera that perception (`phyplan-perception`) sees the scene through: straight above, every goal in view.
cameras:
  - {name: overhead, position: [-0.73, -0.75, 1.95], target: [-0.73, -0.75, 0.1],
     fov: 60, width: 320, height: 240, fps: 30, far: 3.0}
