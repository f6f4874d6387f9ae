# An outdoor parking lot with a lawn strip and a car with an open trunk (the paper's Fig. 1(d), (e)).
name: parking_lot
description: outdoor parking lot; a lawn strip lies between the robot and a car with an open trunk
outdoor: true
bounds: [[0, 0], [12, 8]]
robot_start: [2.0, 1.5, 90]
regions:
  - {label: road, min: [0, 0], max: [12, 8]}
  - {label: sidewalk, min: [0, 0], max: [12, 1.0]}
  - {label: lawn, min: [0, 3.0], max: [8.5, 4.5]}
receptacles:
  - {name: car, kind: car_trunk, label: car trunk, pose: [6.0, 6.4, 180], size: [4.2, 1.8, 0.75], rgba: [0.7, 0.1, 0.1, 1]}
  - {name: park_bench, kind: bench, label: bench, pose: [10.5, 2.0, 90], size: [1.5, 0.45, 0.5], rgba: [0.5, 0.35, 0.2, 1]}
objects:
  - {name: trunk_cart, template: long_cart, on: car, at: [1.85, 0.3], yaw: 90, rgba: [0.2, 0.2, 0.7, 1]}
  - {name: picnic_cart, template: wide_cart, on: car, at: [1.85, -0.4], yaw: 90, rgba: [0.1, 0.6, 0.6, 1]}
  - {name: tv_remote, template: remote, on: park_bench, at: [-0.3, 0.0], yaw: 30, rgba: [0.1, 0.1, 0.1, 1]}
  - {name: toy_car, template: toy_car, on: park_bench, at: [0.3, 0.0], rgba: [0.9, 0.6, 0.0, 1]}
people:
  - {name: passer_by, waypoints: [[11.0, 0.5], [1.0, 0.5]], speed: 1.0, start_time: 5.0, loop: true}
