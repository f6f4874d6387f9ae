# Mobile manipulation under scene change (Table III): the apple is put on the lab table at t = 20 s,
# after the initial scan; GeFF's map is updated online from the frames seen on approach.
name: scene-change
description: fetch the apple from the lab table (it appears after the initial scan)
world: lab
steps:
  - explore: {until: [lab table], timeout: 120}
  - navigate_to: {target: lab table}
  - search_object: {object: apple, within: lab table, retries: 3}
  - grasp: {method: open_push_close}
