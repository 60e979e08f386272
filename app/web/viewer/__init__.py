"""The Viser 3D view in the web process: follower, leader ghost, task objects, drag handle, replay."""

from gelloforce.app.web.viewer.viewer import Viewer, start_viewer

__all__ = ["Viewer", "start_viewer"]
