"""Robot files (TOML, robotfile.py) and the JSON-able robot descriptions a Trajectory keeps
(description.py)."""
