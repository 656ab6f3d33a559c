"""The four mini-corpus sources, one module each, and their registry (name -> `Source` subclass)::

    base.py      SourceBudget (how much of a source to make), Source (scene, features, one episode), helpers
    human.py     Human: two procedural hands, ego_view video + the hand sidecar (LeRobot v3.0)
    robotiq.py   Robotiq: Panda + Robotiq 2F-85, DROID-like (v3.0)
    gr1.py       GR1: GR1 arms + Fourier hands, GR00T-style (v2.0 + modality.json)
    inspire.py   Inspire: the Inspire right hand on a free wrist, the full-pose probe embodiment (v3.0)
"""

from __future__ import annotations

from gala_exp.synth.mini.sources.base import Source, SourceBudget
from gala_exp.synth.mini.sources.gr1 import GR1
from gala_exp.synth.mini.sources.human import Human
from gala_exp.synth.mini.sources.inspire import Inspire
from gala_exp.synth.mini.sources.robotiq import Robotiq

__all__ = ["GR1", "SOURCE_CLASSES", "Human", "Inspire", "Robotiq", "Source", "SourceBudget"]

#: Source name -> class.
SOURCE_CLASSES: dict[str, type[Source]] = {"human": Human, "robotiq": Robotiq, "gr1": GR1, "inspire": Inspire}
