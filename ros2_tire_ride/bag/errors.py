"""Errors of the bag tools: one exception that names the file and the problem.

:class:`BagError` subclasses :class:`~ros2_tire_ride.model.parameters.ParameterError`
so that ``tire-ride bag ...`` (whose ``main`` turns a ParameterError into
exit status 2 and a one-line message) and ``ride_bag`` report it the same
way: ``<file>: <problem>``, never a traceback.
"""
from __future__ import annotations

from pathlib import Path

from ..model.parameters import ParameterError

__all__ = ['BagError']


class BagError(ParameterError):
    """A bag (or one of its files) cannot be read, written or used: ``path`` and ``problem``."""

    def __init__(self, path, problem: str):
        if path is None:                       # a problem with an option, not with a file
            ValueError.__init__(self, problem)
            self.name = ''
        else:
            super().__init__(str(path), problem)
        self.path = Path(path) if path is not None else None
        self.problem = problem
