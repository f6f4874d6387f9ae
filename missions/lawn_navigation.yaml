# Semantics-aware navigation (Fig. 1(e)): reach the car while the grid's affordance cost for
# "lawn" keeps the path off the grass strip between the robot and the car.
name: lawn-navigation
description: go to the car trunk and stay off the lawn
world: parking_lot
steps:
  - explore: {until: [car trunk], timeout: 300}
  - navigate_to: {target: car trunk, avoid: [lawn]}
