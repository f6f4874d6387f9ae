"""pytest plugin for testing skills against mocked hardware (fixtures added by the skills layer)."""
