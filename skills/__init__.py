"""The GeFF skills as py_trees behaviours, with safety guards and recoveries.

Imports `motion`, `perception`, `drivers`; never `sim`.

- `skills.registry.make_skill / make_recoveries / make_step(step_name, params, ctx)`: what the
  executive's tree builder calls for each mission step; `register(SkillSpec(...))` declares a step
  (skills.spec), built-in or a user's.
- `skills.context.RobotContext`, `SkillConfig`: what every skill gets (drivers, cameras,
  perception, clock, run log, worker, planners).
- `skills.actions`: the reusable actions (TurnTo, DriveTo, ArmTo, Look, Gripper, Perceive) on
  `skills.base.Action`; one module per skill (explore, navigate_to, search_object,
  wrist_multiview, part_query, grasp), each a `skills.base.SkillTree` composed of them.
- The planners skills call: `motion.planners` through `skills.context.planners_for(ctx)`.
- `skills.guards.SafetyGuard` / `guarded`, `skills.recoveries.RecoveryNode` (a step's one retry layer) and its actions,
  `skills.timing.ClockTimeout`, `skills.worker.Worker` (deterministic or threaded jobs).
- `skills.hardware.B1Handle` / `Z1Handle`: the drivers as the skills see them.

See docs/skills.md.
"""
