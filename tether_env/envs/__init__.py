"""Gymnasium environment classes: they compose physics, sensors, faults and reward."""
