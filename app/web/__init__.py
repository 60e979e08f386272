"""The gelloforce web app: experimenter console, participant TLX form, jobs and operator view."""

from gelloforce.app.web.main import create_app
from gelloforce.app.web.settings import Settings

__all__ = ["Settings", "create_app"]
