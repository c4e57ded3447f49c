# Bounce: drop a ball onto a 45-degree wedge whose yaw sends it toward the goal box.
name: bounce
description: >
  A ball is released above a wedge; it falls, bounces off the incline and must land in a goal box.
  Actions: the wedge's yaw and the ball's release height. The initial distance is measured from the
  release point (the reference code measured it from the ball's parking spot).
physics: {gravity: 9.8, timestep: 1/960, max_time: 4.0}  # 1/960 s: docs/explanation/tasks.md, departures
objects:
  - {name: floor, type: plane, height: 0.1, friction: 1.0, restitution: 0.0}
  - {name: wedge, type: wedge, size: [0.3, 0.3], incline: pi/4, position: [0, 0, 0.1], fixed: true,
     friction: 0.0, restitution: 1.0, color: [200, 160, 60]}
  - {name: ball, type: sphere, radius: 0.02, mass: 0.0335, position: [0, 0, 1.0],
     friction: 0.0, restitution: 1.0, color: [30, 90, 220]}
  - {name: goal, type: goal, size: [0.1, 0.1], z: 0.1, wall_height: 0.02}
piece: ball
goal: goal
actions:
  - {name: psi, object: wedge, mode: yaw, low: -pi, high: pi, unit: rad,
     description: "wedge yaw; the ball leaves along (sin psi, -cos psi)"}
  - {name: height, object: ball, mode: z, low: 0.5, high: 1.5, unit: m,
     description: "height of the ball's centre at release, above the wedge"}
context:
  goal:
    # the reference's rejection sampler: x ~ U(-0.75, 0.75), y ~ U(-0.75, 0) until |x| > 0.3 and |y| > 0.3
    regions:
      - {x: [-0.75, -0.3], y: [-0.75, -0.3]}
      - {x: [0.3, 0.75], y: [-0.75, -0.3]}
    # a departure: only the goals the bounce can reach, 0.42-0.85 m from the release point (the landing radius
    # spans 0.37-0.89 m over the release heights 0.5-1.5 m in pybullet and MuJoCo; the regions' far corners, up to
    # 1.06 m away, would need a 2 m drop: docs/explanation/tasks.md)
    within: {origin: [0, 0], distance: [0.42, 0.85]}
skills: [throw, bounce, throw]
scoring:
  landing_surfaces: [floor, goal]
# One arm, hung from the ceiling, turns the wedge; a second one on a 0.8 m stand holds the ball above it and lets
# go. The ball leaves the wedge in every direction (psi spans a full turn), low over the floor: no arm's base may
# stand there (the robot simulator checks it over the action space), so both stand above its flight.
robots:
  - {name: wedge_arm, position: [-0.3, -0.3, 1.1], yaw: pi/4, mount: ceiling}
  - {name: ball_arm, position: [0.35, 0.35, 0.9], yaw: -3*pi/4}
# The RGB-D camera that perception (`phyplan-perception`) sees the scene through: straight above, every goal in view.
cameras:
  - {name: overhead, position: [0.0, -0.375, 2.05], target: [0.0, -0.375, 0.1],
     fov: 60, width: 320, height: 240, fps: 30, far: 3.0}
