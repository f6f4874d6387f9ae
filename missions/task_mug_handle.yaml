# The same mission as mug_by_handle.yaml, given as a natural-language task.
name: task-mug-handle
world: kitchen
task: grasp the mug by its handle on the kitchen counter
