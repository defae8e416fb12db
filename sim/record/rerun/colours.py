"""Rerun recording colours: packed ``0xRRGGBBAA`` constants and the colour of each orbit plane.

Planes are coloured by the samples' ``plane`` column when there is one, else by grouping satellites whose
orbit normals (RAAN, inclination) at first sight agree within ``PLANE_TOLERANCE_DEG``.
"""

from __future__ import annotations

import colorsys

import numpy as np

__all__ = ["DE_RGBA", "DI_RGBA", "EQUATORIAL_INC_DEG", "INACTIVE_RGBA", "LIMIT_RGBA", "PLANE_TOLERANCE_DEG",
           "SEPARATION_RGBA", "plane_rgba"]

#: Satellites whose orbit normals differ by less than this (RAAN and inclination) share a plane colour.
PLANE_TOLERANCE_DEG = 2.0
#: Below this inclination the node is undefined; all such satellites form one plane.
EQUATORIAL_INC_DEG = 0.5
INACTIVE_RGBA = 0x808080FF
LIMIT_RGBA = 0xFF3030FF
SEPARATION_RGBA = 0x40A0FFFF
DE_RGBA, DI_RGBA = 0xFFA030FF, 0x30E0E0FF


def plane_rgba(plane: int) -> int:
    """Packed ``0xRRGGBBAA`` colour of plane number ``plane`` (hues spaced by the golden ratio)."""
    r, g, b = colorsys.hsv_to_rgb((int(plane) * 0.6180339887498949) % 1.0, 0.75, 0.95)
    return (round(r * 255) << 24) | (round(g * 255) << 16) | (round(b * 255) << 8) | 0xFF


def plane_angles_deg(r_m: np.ndarray, v_mps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """RAAN and inclination of the orbit normal ``h = r x v``; ``r, v`` are ``(n, 3)``; degrees ``(n,)``.

    ``i = acos(h_z / |h|)``, ``raan = atan2(h_x, -h_y)`` (Vallado, *Fundamentals of Astrodynamics and
    Applications*, 4th ed., algorithm 9, RV2COE); RAAN is 0 below ``EQUATORIAL_INC_DEG``, where it is
    undefined.
    """
    h = np.cross(r_m, v_mps)
    inc = np.degrees(np.arccos(np.clip(h[:, 2] / np.linalg.norm(h, axis=1), -1.0, 1.0)))
    raan = np.degrees(np.arctan2(h[:, 0], -h[:, 1])) % 360.0
    return np.where(inc < EQUATORIAL_INC_DEG, 0.0, raan), inc


class PlaneBook:
    """Numbers planes in order of first sight; a satellite joins the first plane within tolerance."""

    def __init__(self) -> None:
        self._raan: list[float] = []
        self._inc: list[float] = []

    def assign(self, raan_deg: np.ndarray, inc_deg: np.ndarray) -> np.ndarray:
        out = np.empty(len(raan_deg), dtype=np.int64)
        for k in np.argsort(raan_deg, kind="stable"):
            d_raan = np.abs((np.asarray(self._raan) - raan_deg[k] + 180.0) % 360.0 - 180.0)
            d_inc = np.abs(np.asarray(self._inc) - inc_deg[k])
            hit = np.flatnonzero((d_raan < PLANE_TOLERANCE_DEG) & (d_inc < PLANE_TOLERANCE_DEG))
            out[k] = hit[0] if hit.size else len(self._raan)
            if not hit.size:
                self._raan.append(float(raan_deg[k]))
                self._inc.append(float(inc_deg[k]))
        return out
