"""Fixtures shipped for tests: the box scene of the kernel tests and benchmarks, and simulated
peers of the Franka and RealSense drivers."""
