# Part-level manipulation (Table I, cart-bar): a toy cart in the car's open trunk, grasped by its bar,
# in the outdoor parking lot (Fig. 1(d)); the lawn strip is kept off on the way.
name: cart-by-bar
description: grab the cart by its bar from the car trunk and stay off the lawn
world: parking_lot
steps:
  - explore: {until: [car trunk], timeout: 300}
  - navigate_to: {target: car trunk, avoid: [lawn]}
  - search_object: {object: cart, within: car trunk}
  - wrist_multiview: {views: 3}
  - part_query: {part: bar, negatives: [basket, wheel]}
  - grasp: {method: open_push_close}
