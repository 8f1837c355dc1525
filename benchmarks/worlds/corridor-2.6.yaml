name: corridor-2.6
description: a straight 8 m corridor, 2.6 m wide, between start and goal (the drive-train measurement of docs/REALITY.md)
arena: {width: 20.0, height: 15.0}
robot: {x: 2.0, y: 7.5, yaw: 0.0}
goal: {x: 18.0, y: 7.5}
obstacles:
  - {shape: box, x: 10.0, y: 3.1, length: 8.0, width: 6.2, yaw: 0.0}
  - {shape: box, x: 10.0, y: 11.9, length: 8.0, width: 6.2, yaw: 0.0}
max_steps: 600
