"""The report's side studies, each in a folder of the same shape: ``study.py`` (``run`` →
``Result``, with ``Result.to_dict()``), ``text.py`` (``markdown``), ``figures.py``
(``figures``); :mod:`.tracking` holds how they all measure tracking.
"""

__all__ = ["delay", "robustness", "rig", "tracking"]
