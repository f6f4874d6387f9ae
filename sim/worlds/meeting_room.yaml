# A 30 m² meeting room entered through a narrow entrance (the paper's Fig. 1(b)).
name: meeting_room
description: 30 m² meeting room behind a 0.85 m entrance; the robot starts in the lobby outside
bounds: [[0, 0], [6, 5]]
robot_start: [1.0, 0.6, 0]
walls:
  - {start: [0, 0], end: [6, 0]}
  - {start: [6, 0], end: [6, 5]}
  - {start: [6, 5], end: [0, 5]}
  - {start: [0, 5], end: [0, 0]}
  # The partition between lobby (y < 1.3) and room, with the narrow entrance.
  - {start: [0, 1.3], end: [6, 1.3], doorways: [{at: 3.0, width: 0.85}]}
regions:
  - {label: floor, min: [0, 0], max: [6, 1.3]}
  - {label: carpet, min: [0, 1.3], max: [6, 5]}
receptacles:
  - {name: meeting_table, kind: table, label: meeting table, pose: [3.0, 3.4, 0], size: [2.0, 0.9, 0.74], rgba: [0.5, 0.33, 0.2, 1]}
  - {name: sideboard, kind: cabinet, label: sideboard, pose: [5.7, 3.2, 90], size: [1.2, 0.45, 0.8], rgba: [0.3, 0.3, 0.32, 1]}
objects:
  - {name: notebook, template: notebook, on: meeting_table, at: [-0.6, -0.2], yaw: 15, rgba: [0.1, 0.3, 0.7, 1]}
  - {name: marker, template: marker, on: meeting_table, at: [-0.2, -0.25], yaw: 70, rgba: [0.1, 0.1, 0.1, 1]}
  - {name: stapler, template: stapler, on: meeting_table, at: [0.5, -0.2], yaw: -20, rgba: [0.15, 0.15, 0.15, 1]}
  - {name: meeting_mug, template: tall_mug, on: meeting_table, at: [0.1, 0.2], yaw: 200, rgba: [0.95, 0.95, 0.95, 1]}
  - {name: meeting_cart, template: narrow_cart, on: sideboard, at: [0.0, 0.0], yaw: 90, rgba: [0.7, 0.2, 0.2, 1]}
  - {name: water_bottle, template: bottle, on: sideboard, at: [0.4, 0.05], rgba: [0.4, 0.7, 0.95, 1], appear_at: 15.0}
