"""Robustness: the controller over uncertain tissues, robots, sensors and set-points."""
