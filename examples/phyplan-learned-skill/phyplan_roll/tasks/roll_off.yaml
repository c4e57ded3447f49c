# Roll off: swing the pendulum into a ball on a table, so that it slips, rolls off the table's edge and lands on
# the goal patch on the floor. The table's rolling friction is hidden and changes from context to context.
name: roll_off
description: >
  A pendulum strikes a ball resting on a table; the ball slips, then rolls, leaves the table's edge and must
  land on the goal patch on the floor. The table's rolling friction is hidden.
physics: {gravity: 9.8, timestep: 1/240, max_time: 4.0, max_angular_speed: 1000}
objects:
  - {name: floor, type: plane, height: 0.1, friction: 1.0, restitution: 0.0}
  - {name: table, type: box, size: [1.2, 1.2, 0.31], position: [-0.45, -0.45, 0.255], fixed: true,
     friction: 0.3, rolling_friction: 0.001, restitution: 0.0, color: [150, 110, 80]}
  - {name: ball, type: sphere, radius: 0.02, mass: 0.01, position: [0, 0, 0.43], friction: 1.0,
     restitution: 0.8, color: [30, 90, 220]}
  # The bob's centre is level with the ball's: 0.035 = bob half-size 0.015 + ball radius 0.02.
  - {name: pendulum, type: pendulum, pivot: [0.035, 0, 0.73], length: 0.3, bob_size: 0.03, bob_mass: 0.5,
     friction: 0.0, restitution: 1.0}
  - {name: goal, type: goal, size: [0.1, 0.1], z: 0.1, thickness: 0.002, collide: false}
ignore_collisions: [[pendulum, table]]
piece: ball
goal: goal
actions:
  - {name: phi, object: pendulum, mode: yaw, pivot: [0, 0], low: 0, high: pi/2, unit: rad,
     description: "yaw of the swing plane; the ball leaves toward -(cos phi, sin phi)"}
  - {name: theta, object: pendulum, mode: release_angle, low: pi/12, high: pi/2, unit: rad,
     description: "release angle of the bob from the vertical"}
context:
  goal:
    polar: {origin: [0, 0], angle: [-pi, -pi/2], distance: [1.5, 1.9]}
latents:
  - {name: rolling_friction, object: table, property: rolling_friction, low: 0.0005, high: 0.002,
     description: "rolling friction of the table (m): how fast a rolling ball slows"}
skills: [swing, hit, roll, throw]
scoring:
  landing_surfaces: [floor]
