# Launch: swing the pendulum into a ball resting on a pillar so that it flies into the goal box.
# Coordinates follow the reference code (z up, metres); the floor is the top of its 0.1 m base table.
name: launch
description: >
  A pendulum strikes a very light ball off a pillar; the ball flies and must land in a goal box on the
  floor that the robot cannot reach. Actions: the pendulum's swing plane and its release angle.
physics: {gravity: 9.8, timestep: 1/240, max_time: 4.0}
objects:
  - {name: floor, type: plane, height: 0.1, friction: 1.0, restitution: 0.0}
  - {name: pillar, type: box, size: [0.05, 0.05, 0.3], position: [0, 0, 0.25], fixed: true,
     friction: 0.0, restitution: 1.0, color: [120, 120, 120]}
  - {name: ball, type: sphere, radius: 0.02, mass: 3.35e-5, position: [0, 0, 0.42],
     friction: 0.0, restitution: 1.0, color: [30, 90, 220]}
  # The bob's lowest point touches the ball: 0.035 = bob half-size 0.015 + ball radius 0.02.
  - {name: pendulum, type: pendulum, pivot: [0.035, 0, 0.72], length: 0.3, bob_size: 0.03, bob_mass: 0.5,
     friction: 0.0, restitution: 1.0}
  - {name: goal, type: goal, size: [0.1, 0.1], z: 0.1, wall_height: 0.02}
piece: ball
goal: goal
actions:
  - {name: phi, object: pendulum, mode: yaw, pivot: [0, 0], low: 0, high: pi/2, unit: rad,
     description: "yaw of the swing plane; the ball leaves toward -(cos phi, sin phi)"}
  - {name: theta, object: pendulum, mode: release_angle, low: pi/12, high: pi/2, unit: rad,
     description: "release angle of the bob from the vertical"}
context:
  goal:
    polar: {origin: [0, 0], angle: [-pi, -pi/2], distance: [0.3, 0.6]}
skills: [swing, hit, throw]
scoring:
  landing_surfaces: [floor, goal]
# The arm that swings the pendulum out: it stands beside the scene, on the far side from the goals.
robots:
  - {name: arm, position: [0.5, 0.5, 0.1], yaw: -3*pi/4}
# The RGB-D camera that perception (`phyplan-perception`) sees the scene through: straight above, every goal in view.
cameras:
  - {name: overhead, position: [-0.28, -0.3, 1.25], target: [-0.28, -0.3, 0.1],
     fov: 60, width: 320, height: 240, fps: 30, far: 3.0}
