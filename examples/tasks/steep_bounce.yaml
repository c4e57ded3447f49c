# A task written without Python: Bounce with a steeper, bouncier-than-usual wedge and a wider goal.
# Check it with `phyplan check examples/tasks/steep_bounce.yaml`; run it with
# `phyplan run examples/tasks/steep_bounce.yaml --planner random --out runs/steep`.
name: steep_bounce
description: A ball dropped onto a 60-degree wedge must bounce into a goal box.
objects:
  - {name: floor, type: plane, height: 0.0}
  - {name: wedge, type: wedge, size: [0.3, 0.2], incline: pi/3, fixed: true, restitution: 0.9}
  - {name: ball, type: sphere, radius: 0.02, mass: 0.03, position: [0, 0, 1.0], restitution: 1.0, friction: 0.0}
  - {name: goal, type: goal, size: [0.15, 0.15], z: 0.0, wall_height: 0.03}
piece: ball
goal: goal
actions:
  - {name: psi, object: wedge, mode: yaw, low: -pi, high: pi, unit: rad}
  - {name: height, object: ball, mode: z, low: 0.6, high: 1.5, unit: m}
context:
  goal:
    polar: {angle: [-pi, pi], distance: [0.4, 1.2]}
scoring:
  landing_surfaces: [floor, goal]
