"""Scene files (.toml) and scene modules (.py) of the project."""
