"""The model: Robot and Segment, the coordinate charts, input validation, the parameter layout
the backends share, and the near-straight warnings and thresholds (docs/model.md)."""
