# Dynamic scene (Fig. 1(a)): a visitor walks into the lab at t = 8 s across the robot's way to the
# workbench; people are lethal on the grid, so the path is replanned around them.
name: person-walks-in
description: go to the workbench while a person walks in, then fetch the hammer
world: lab
steps:
  - explore: {until: [workbench], timeout: 240}
  - navigate_to: {target: workbench, avoid: [person]}
  - search_object: {object: hammer, within: workbench}
  - grasp: {method: open_push_close}
