"""usvnav: deep-reinforcement-learning path planning for unmanned surface vehicles (Zhou et al., IEEE Access 2019).

Importing the package registers the Gymnasium environments (``usvnav/SingleUSV-v0``).
"""

__version__ = "0.1.0"

from usvnav import envs as _envs  # noqa: E402,F401  (registers the Gymnasium ids)
