"""Natural-language tasks into missions."""
