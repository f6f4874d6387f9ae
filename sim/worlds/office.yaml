# A 15 m² office: a desk, a bookshelf, a service cart.
name: office
description: 15 m² office with a desk, a bookshelf and a service cart
bounds: [[0, 0], [5, 3]]
robot_start: [1.0, 1.4, 0]
walls:
  - {start: [0, 0], end: [5, 0]}
  - {start: [5, 0], end: [5, 3]}
  - {start: [5, 3], end: [0, 3]}
  - {start: [0, 3], end: [0, 0], doorways: [{at: 1.5, width: 1.0}]}
regions:
  - {label: carpet, min: [0, 0], max: [5, 3]}
receptacles:
  - {name: desk, kind: desk, label: desk, pose: [3.8, 2.55, 180], size: [1.4, 0.7, 0.74], rgba: [0.35, 0.25, 0.18, 1]}
  - {name: bookshelf, kind: shelf, label: bookshelf, pose: [4.75, 1.0, 90], size: [1.0, 0.4, 0.65], rgba: [0.55, 0.4, 0.25, 1]}
  - {name: service_cart, kind: cart, label: service cart, pose: [2.2, 0.45, 0], size: [0.8, 0.5, 0.8], rgba: [0.6, 0.6, 0.65, 1]}
objects:
  - {name: tape_roll, template: tape, on: desk, at: [-0.5, 0.1], rgba: [0.8, 0.8, 0.7, 1]}
  - {name: computer_mouse, template: computer_mouse, on: desk, at: [0.2, 0.15], rgba: [0.2, 0.2, 0.22, 1]}
  - {name: glue_stick, template: glue_stick, on: desk, at: [0.45, -0.1], rgba: [0.9, 0.8, 0.1, 1]}
  - {name: espresso_cup, template: espresso_cup, on: desk, at: [-0.15, 0.12], yaw: 90, rgba: [0.95, 0.95, 0.9, 1]}
  - {name: phone, template: phone, on: bookshelf, at: [-0.3, 0.0], yaw: 10, rgba: [0.05, 0.05, 0.05, 1]}
  - {name: wrench, template: wrench, on: service_cart, at: [-0.15, 0.0], yaw: 90, rgba: [0.6, 0.6, 0.65, 1]}
  - {name: brush, template: brush, on: service_cart, at: [0.2, 0.05], yaw: 90, rgba: [0.8, 0.3, 0.1, 1]}
  - {name: office_cart, template: cart, on: bookshelf, at: [0.25, 0.0], yaw: 180, rgba: [0.2, 0.4, 0.8, 1]}
