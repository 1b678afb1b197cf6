"""The controllers a scenario can name (``controller = "thesis"``).

Each entry is a factory ``(ControllerContext) -> Controller`` (see :mod:`mjquad.control.protocol`).
A user adds one before the run::

    from mjquad.control.registry import CONTROLLERS

    @CONTROLLERS.register("my-law")
    def make(ctx):
        return MyLaw(ctx)
"""

from __future__ import annotations

from mjquad.control.predictor import PredictorController
from mjquad.control.protocol import ControllerFactory
from mjquad.control.thesis import ThesisController
from mjquad.core.registry import Registry

CONTROLLERS: Registry[ControllerFactory] = Registry("controller", "controller")
CONTROLLERS.register("thesis", ThesisController)
CONTROLLERS.register("predictor", PredictorController)
