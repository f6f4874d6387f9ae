# Object-level fetch (the paper's Table I, object-level): find the dining table, then the banana on it,
# and grasp it with open-push-close at the object's centroid.
name: fetch-banana
description: object-level mobile manipulation in the community kitchen
world: kitchen
steps:
  - explore: {until: [dining table], timeout: 240}
  - navigate_to: {target: dining table}
  - search_object: {object: banana, within: dining table}
  - grasp: {method: open_push_close}
