"""Fixtures shipped for tests: simulated peers of the Franka and RealSense drivers."""
