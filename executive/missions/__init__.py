"""Missions: the model built from the skill registry, mission files and their validation (file:line errors), the schema, and the mission's world."""
