"""grasping subpackage."""
