# A 60 m² community kitchen (the default world): a counter with a mug, a dining table, a shelf.
name: kitchen
description: 60 m² community kitchen; a mug on the kitchen counter; a second mug appears at t = 30 s
bounds: [[0, 0], [10, 6]]
robot_start: [5.0, 2.0, 90]
walls:
  - {start: [0, 0], end: [10, 0], doorways: [{at: 8.5, width: 1.2}]}
  - {start: [10, 0], end: [10, 6]}
  - {start: [10, 6], end: [0, 6]}
  - {start: [0, 6], end: [0, 0]}
regions:
  - {label: floor, min: [0, 0], max: [10, 6]}
  - {label: tile, min: [0, 3.8], max: [6, 6]}
  - {label: carpet, min: [6.5, 2.5], max: [9.5, 5.5]}
receptacles:
  - {name: kitchen_counter, kind: counter, label: kitchen counter, pose: [3.0, 5.65, 180], size: [3.0, 0.6, 0.9], rgba: [0.85, 0.85, 0.85, 1]}
  - {name: kitchen_island, kind: counter, label: kitchen island, pose: [3.0, 3.0, 0], size: [1.6, 0.8, 0.9], rgba: [0.4, 0.3, 0.25, 1]}
  - {name: dining_table, kind: table, label: dining table, pose: [8.0, 4.0, 90], size: [1.6, 0.9, 0.75], rgba: [0.6, 0.45, 0.3, 1]}
  - {name: pantry_shelf, kind: shelf, label: pantry shelf, pose: [0.3, 1.5, -90], size: [1.2, 0.45, 0.7], rgba: [0.9, 0.9, 0.85, 1]}
objects:
  - {name: red_mug, template: mug, on: kitchen_counter, at: [0.3, 0.15], yaw: 30, rgba: [0.85, 0.15, 0.12, 1]}
  - {name: soda_can, template: can, on: kitchen_counter, at: [-0.6, 0.0], rgba: [0.9, 0.1, 0.1, 1]}
  - {name: spatula, template: spatula, on: kitchen_counter, at: [1.0, 0.0], yaw: 60, rgba: [0.1, 0.1, 0.1, 1]}
  - {name: water_bottle, template: bottle, on: kitchen_island, at: [-0.4, 0.1], rgba: [0.3, 0.6, 0.95, 1]}
  - {name: bowl, template: bowl, on: kitchen_island, at: [0.3, -0.1], rgba: [0.95, 0.9, 0.7, 1]}
  - {name: banana, template: banana, on: dining_table, at: [0.3, 0.1], yaw: 20, rgba: [0.95, 0.85, 0.2, 1]}
  - {name: blue_mug, template: wide_mug, on: dining_table, at: [-0.3, -0.1], yaw: 120, rgba: [0.15, 0.3, 0.8, 1]}
  - {name: sponge, template: sponge, on: pantry_shelf, at: [0.3, 0.0], rgba: [0.95, 0.9, 0.2, 1]}
  - {name: green_mug, template: mug, on: dining_table, at: [0.0, 0.2], yaw: -60, rgba: [0.2, 0.7, 0.3, 1], appear_at: 30.0}
