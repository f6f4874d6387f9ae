# A 25 m² lab after the paper's Fig. 1(a): a person walks in through the door while the robot works.
name: lab
description: 25 m² lab; a person walks in through the door at t = 8 s; an apple appears at t = 20 s
bounds: [[0, 0], [5, 5]]
robot_start: [1.2, 1.2, 45]
walls:
  - {start: [0, 0], end: [5, 0]}
  - {start: [5, 0], end: [5, 5], doorways: [{at: 3.8, width: 1.0}]}
  - {start: [5, 5], end: [0, 5]}
  - {start: [0, 5], end: [0, 0]}
regions:
  - {label: floor, min: [0, 0], max: [5, 5]}
  - {label: carpet, min: [0.3, 3.2], max: [2.3, 4.7]}
receptacles:
  - {name: lab_table, kind: table, label: lab table, pose: [2.8, 3.9, 0], size: [1.4, 0.7, 0.72], rgba: [0.75, 0.75, 0.72, 1]}
  - {name: workbench, kind: counter, label: workbench, pose: [4.55, 1.6, 90], size: [1.6, 0.6, 0.85], rgba: [0.45, 0.5, 0.55, 1]}
  - {name: lab_shelf, kind: shelf, label: shelf, pose: [0.35, 2.3, -90], size: [1.0, 0.4, 0.6], rgba: [0.6, 0.45, 0.3, 1]}
objects:
  - {name: toy_block, template: toy_block, on: lab_table, at: [-0.45, 0.1], rgba: [0.9, 0.2, 0.2, 1]}
  - {name: tennis_ball, template: ball, on: lab_table, at: [0.4, -0.1], rgba: [0.8, 0.95, 0.2, 1]}
  - {name: teddy_bear, template: teddy_bear, on: lab_shelf, at: [0.25, 0.0], rgba: [0.6, 0.4, 0.2, 1]}
  - {name: screwdriver, template: screwdriver, on: workbench, at: [-0.4, 0.05], yaw: 90, rgba: [0.9, 0.5, 0.1, 1]}
  - {name: hammer, template: hammer, on: workbench, at: [0.3, 0.0], yaw: 80, rgba: [0.2, 0.3, 0.8, 1]}
  - {name: lab_cart, template: cart, on: lab_shelf, at: [-0.25, 0.0], yaw: 180, rgba: [0.2, 0.6, 0.3, 1]}
  - {name: apple, template: apple, on: lab_table, at: [0.0, -0.15], rgba: [0.8, 0.1, 0.1, 1], appear_at: 20.0}
people:
  - {name: visitor, waypoints: [[6.5, 3.8], [4.3, 3.8], [3.0, 2.4]], speed: 0.7, start_time: 8.0}
