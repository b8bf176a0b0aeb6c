"""Built-in scene files (TOML), addressable by name: ``telesph run dam_break_2d``."""
