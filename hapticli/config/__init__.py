"""Configuration files (TOML): arms, and the typed objects the rest of the tool uses."""
