# Part-level manipulation (Table I, tool-grip): the screwdriver on the lab's workbench, by its grip.
name: tool-by-grip
description: pick up the screwdriver by its grip from the workbench
world: lab
steps:
  - explore: {until: [workbench], timeout: 240}
  - navigate_to: {target: workbench}
  - search_object: {object: screwdriver, within: workbench, negatives: [hammer]}
  - wrist_multiview: {views: 3}
  - part_query: {part: grip, negatives: [shank, tip]}
  - grasp: {method: open_push_close}
