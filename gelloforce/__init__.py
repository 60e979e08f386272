"""gelloforce: force-feedback GELLO teleoperation, force-aware ACT, user studies.

Everything installs under this one import name. The subpackages live in the top-level
folders of the repository (``app/``, ``control/``, ``sim/``, ``learning/``,
``studies/``, ``frontend/``, ``episode/``); ``gelloforce/<name>`` are committed relative
links to them, so a checkout reads as the user asked for, tools (and ``python -m
gelloforce``) read it as this package, and site-packages gets exactly one package.

Layers, top to bottom (a package imports only those below it; the contract is checked
by import-linter, ``[tool.importlinter]`` in ``pyproject.toml``):

- ``gelloforce.app``: the command line and the web app (FastAPI + Viser);
- ``gelloforce.studies``: user studies (SQLite through SQLAlchemy, NASA-TLX, statistics);
- ``gelloforce.learning``: ACT, training, evaluation, experiments, dataset formats;
- ``gelloforce.sim``: the MuJoCo Panda, the virtual GELLO, tasks and scripted experts;
- ``gelloforce.control``: the GELLO driver, follower adapters, the FP loop, the recorder;
- ``gelloforce.episode``: the episode file format every layer reads and writes.

``gelloforce.frontend`` holds the web app's templates and static files only.
docs/architecture.md has the picture and where new code goes.
"""

__version__ = "0.1.0"
