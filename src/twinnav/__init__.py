"""twinnav: TD3 navigation deployed through a self-improving digital twin.

Phases, by folder:

* ``sim/``, ``envs/``, ``agent/`` -- simulate and pre-train (phase 1)
* ``robots/``, ``twin/`` -- mirror the physical robot in a twin, check, retrain (phase 2)
* ``human/`` -- human-assisted retraining (phase 3)

Importing the package registers the Gymnasium ids (``twinnav/LidarNav-v0``, one per suite family:
``twinnav/LidarNav-UTrap-v0``, ...); that imports
gymnasium alone, not torch, numba or the simulator (docs/GYM.md).
"""

__version__ = "0.1.0"

from twinnav.envs import register_envs  # noqa: E402  (after __version__, which others read)

register_envs()
