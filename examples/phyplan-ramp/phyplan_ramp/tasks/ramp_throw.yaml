# A task whose skill chain starts with this package's own skill: the ball rolls down a ramp, then flies.
# The ramp turns about the ball's resting point, so the ball stays where it is on the incline.
name: ramp_throw
description: A ball rolls down a 30-degree ramp and flies off its lower edge; aim the ramp at the goal.
objects:
  - {name: floor, type: plane, height: 0.0}
  - {name: ramp, type: wedge, size: [0.2, 0.4], incline: pi/6, position: [0, 0, 0.6], fixed: true, friction: 1.0}
  # resting on the incline: z = 0.6 + (0.15 + 0.2)·tan 30° + 0.02 / cos 30°
  - {name: ball, type: sphere, radius: 0.02, mass: 0.03, position: [0, 0.15, 0.82519], friction: 1.0}
  - {name: goal, type: goal, size: [0.1, 0.1], z: 0.0, wall_height: 0.02}
piece: ball
goal: goal
actions:
  - {name: psi, object: ramp, mode: yaw, pivot: [0, 0.15], low: -pi, high: pi, unit: rad,
     description: "ramp yaw; the ball rolls off toward (sin psi, -cos psi)"}
context:
  goal:
    polar: {origin: [0, 0.15], angle: [-pi, pi], distance: [0.65, 0.8]}
skills: [ramp-roll, throw]
scoring:
  landing_surfaces: [floor, goal]
