"""Seeing what the robot did: episode pictures, a video and a Rerun recording.

The episode loops call an :class:`~nbv_mj.viz.observer.EpisodeObserver`; none is passed by
default. Only :mod:`nbv_mj.viz.film` and :mod:`nbv_mj.viz.overview` touch MuJoCo; the observer,
the episode log and the Rerun recorder work from the hardware episode as well.
"""
