"""Atmosphere models behind one protocol (:class:`sim.forces.atmosphere.base.Atmosphere`).

The NRLMSIS and Vallado models and the factory are imported on first use (NRLMSIS pulls in pymsis
and scipy's interpolation, which would slow down every command's start-up).
"""

from sim.forces.atmosphere.base import Atmosphere, LocalFit, fit_log_density
from sim.forces.atmosphere.exponential import ExponentialAtmosphere, implausible_density

__all__ = ["Atmosphere", "LocalFit", "fit_log_density", "ExponentialAtmosphere", "implausible_density",
           "NrlmsisAtmosphere", "ValladoAtmosphere", "atmosphere_from_settings", "make_atmosphere"]

_LAZY = {"NrlmsisAtmosphere": "sim.forces.atmosphere.nrlmsis", "ValladoAtmosphere": "sim.forces.atmosphere.vallado",
         "atmosphere_from_settings": "sim.forces.atmosphere.factory",
         "make_atmosphere": "sim.forces.atmosphere.factory"}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(name)
