"""Injection biases: the common offsets of a launch batch, added to the flown mean elements.

The seeded injection errors (``injection_sigma_*``) are zero-mean and independent per satellite; a launch
batch also leaves all of its satellites off their slots in the same way, a little high or low, a little off in
inclination, node and phase together. Those common offsets are the ``injection_bias_*`` keys of a scenario:
``[spacecraft]`` defaults, overridden by a ``[[shells]]`` or ``[[satellites]]`` table, then, for the satellites of
a shell, by the ``[[plane_biases]]`` entry of their plane and last by the entry of their slot.

They are added (with the seeded errors) to the flown mean elements only; the nominal slots stay nominal, so the
keeping policies see the biases as deviations from their slots (:func:`sim.jobs.assemble.build_setup`).

Examples
--------
>>> import numpy as np
>>> inc = bias_increments(np.array([-150.0, 1e-4, np.pi / 2, 1e-4, 0.0, 0.0]))
>>> [round(float(x), 12) for x in inc]
[-150.0, 0.0, 0.0001, 0.0001, 0.0, 0.0]
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sim.kernels.shapes import as_rows, like_input

#: ``(SI key of the records, key as written in files)`` of each bias, in the column order of :func:`satellite_biases`.
BIAS_KEYS = (("injection_bias_a_m", "injection_bias_a_m"), ("injection_bias_e", "injection_bias_e"),
             ("injection_bias_e_angle_rad", "injection_bias_e_angle_deg"),
             ("injection_bias_i_rad", "injection_bias_i_deg"), ("injection_bias_raan_rad", "injection_bias_raan_deg"),
             ("injection_bias_phase_rad", "injection_bias_phase_deg"))


def bias_increments(bias: np.ndarray) -> np.ndarray:
    """Increments of the mean nonsingular elements made by injection biases.

    Parameters
    ----------
    bias : (6,) or (n, 6) array
        ``(da_m, e_b, w_rad, di_rad, draan_rad, dalpha_rad)``, the columns of :data:`BIAS_KEYS`: semi-major axis
        offset (m), magnitude (dimensionless) and direction (rad) of the eccentricity-vector offset, offsets of
        inclination, right ascension of the node and mean argument of latitude (rad).

    Returns
    -------
    (6,) or (n, 6) array
        Increments of ``(a_m, ex, ey, i_rad, raan_rad, alpha_rad)``. The eccentricity vector of the near-circular
        elements is ``(ex, ey) = e (cos argp, sin argp)`` (Eckstein & Hechler's nonsingular elements, see
        :mod:`sim.kernels.elements`), so an offset of magnitude ``e_b`` pointing at argument of perigee ``w`` is
        ``(dex, dey) = e_b (cos w, sin w)``; the other elements are offset as given.
    """
    b2, single = as_rows(bias, "bias")
    out = b2.copy()
    out[:, 1] = b2[:, 1] * np.cos(b2[:, 2])
    out[:, 2] = b2[:, 1] * np.sin(b2[:, 2])
    return like_input(out, single)


def satellite_biases(craft: Sequence, where: Sequence[str], shell_of: np.ndarray, plane_of: np.ndarray,
                     slot_of: np.ndarray, plane_biases: Sequence = ()) -> tuple[np.ndarray, np.ndarray]:
    """Every satellite's injection biases and the table each one comes from.

    Parameters
    ----------
    craft : n spacecraft records (the effective ``[spacecraft]`` keys of each satellite's table).
    where : n table names, ``"shells[0]"``, ``"satellites[2]"``: where each satellite's spacecraft keys are set.
    shell_of : (n,) int, 0-based index of the satellite's shell, -1 for a satellite not made by a shell.
    plane_of, slot_of : (n,) int, 0-based plane within the shell and slot within the plane.
    plane_biases : the scenario's ``[[plane_biases]]`` records (``shell``, ``plane``, ``slot`` counted from 1;
        ``None`` for a bias the entry leaves to the shell).

    Returns
    -------
    bias : (n, 6) float array, the columns of :data:`BIAS_KEYS` in SI (m, -, rad, rad, rad, rad).
    source : (n, 6) object array, the table that set each value (``"plane_biases[1]"`` where an entry did).
    """
    n = len(craft)
    bias = np.array([[getattr(c, key) or 0.0 for key, _ in BIAS_KEYS] for c in craft], dtype=float).reshape(n, 6)
    source = np.array([[w] * 6 for w in where], dtype=object).reshape(n, 6)
    shell_of, plane_of, slot_of = (np.asarray(x, dtype=int) for x in (shell_of, plane_of, slot_of))
    members: dict[tuple, list[int]] = {}  # (shell, plane) and (shell, plane, slot), 0-based -> satellites
    if len(plane_biases):
        for i, (sh, pl, sl) in enumerate(zip(shell_of.tolist(), plane_of.tolist(), slot_of.tolist(), strict=True)):
            members.setdefault((sh, pl), []).append(i)
            members.setdefault((sh, pl, sl), []).append(i)
    # a plane's entries first, so that a slot's entry overrides its plane's
    for j, entry in sorted(enumerate(plane_biases), key=lambda item: item[1].slot is not None):
        group = (entry.shell - 1, entry.plane - 1) + (() if entry.slot is None else (entry.slot - 1,))
        hit = np.array(members.get(group, ()), dtype=int)
        for col, (key, _) in enumerate(BIAS_KEYS):
            value = getattr(entry, key)
            if value is not None:
                bias[hit, col] = value
                source[hit, col] = f"plane_biases[{j}]"
    return bias, source
