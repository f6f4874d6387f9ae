"""The GeFF skills as py_trees behaviours, with safety guards and recoveries.

Imports `motion`, `perception`, `drivers`; never `sim`.

- `skills.registry.make_skill / make_recoveries / make_step(step_name, params, ctx)`: what the
  executive's tree builder calls for each mission step; `register(SkillSpec(...))` declares a step
  (skills.spec), built-in or a user's.
- `skills.context.RobotContext`, `SkillConfig`: what every skill gets (drivers, cameras,
  perception, clock, run log, worker, planners).
- One module per skill: explore, navigate_to, search_object, wrist_multiview, part_query, grasp.
- `skills.guards.SafetyGuard` / `guarded`, `skills.recoveries.RecoveryNode` and its actions,
  `skills.timing.ClockTimeout`, `skills.worker.Worker` (deterministic or threaded jobs).
- `skills.hardware.B1Handle` / `Z1Handle`: the drivers as the skills see them.

See docs/skills.md.
"""
