# Part-level manipulation (Table I, mug-handle): the README's main task, written out as steps.
name: mug-by-handle
description: grasp the mug by its handle on the kitchen counter
world: kitchen
steps:
  - explore: {until: [kitchen counter], timeout: 240}
  - navigate_to: {target: kitchen counter}
  - search_object: {object: mug, within: kitchen counter}
  - wrist_multiview: {views: 3}
  - part_query: {part: handle}
  - grasp: {method: open_push_close}
