"""What a mission runs against: the session protocol, the simulated session (MuJoCo in lock-step) and the hardware session."""
