"""Rerun recorder: a run's tables as a Rerun 0.41 recording (an ``.rrd`` file or a live viewer).

This face is the family's only entry (import from ``sim.record.rerun``, never from its modules; the jobs
load it lazily, since ``rerun`` is heavy and needed only with ``--rrd``/``--spawn`` or a replay). The
modules: :mod:`.schema` (table columns, :class:`RecordingMeta`), :mod:`.colours` (plane colours),
:mod:`.blueprint` (viewer layout), :mod:`.dense` (the dense track between samples, numpy only),
:mod:`.recorder` (:class:`RerunRecorder`, :func:`write_rrd`, the viewer's address :func:`find_viewer`,
:func:`check_bind`) and :mod:`.read` (:func:`read_rrd`); they are the only modules of keepsim that import
``rerun``. Everything is sent with the columnar API (``send_columns``): one call per entity and flush, never
one call per sample.

Entity layout (``<sat>``, ``<chief>``, ``<deputy>``: satellite ids, escaped as entity-path parts)
-------------------------------------------------------------------------------------------------
====================================  ============  ============================================
entity                                archetype     values and unit
====================================  ============  ============================================
``earth``                             Ellipsoids3D  ellipsoid ``(re, re, re (1 - f))``, km, static
``earth`` (temporal)                  Transform3D   rotation about +Z by GMST (inertial frame only)
``fleet/<sat>/position``              Points3D      the current-position marker: position every
                                                    ``dense_step_s`` (240 s), km, from
                                                    :mod:`sim.record.rerun.dense`, drawn latest-at
                                                    (one point per satellite); its plane's colour,
                                                    grey while the status is not ``active``
``fleet/<sat>/path``                  LineStrips3D  the segment from the previous dense position, km,
                                                    only if at most one step back (the views draw
                                                    the last orbit of them)
``fleet/<sat>/burns``                 Points3D      a marker at each executed burn, km
``map/grid``, ``map/<sat>/position``, LineStrips2D, graticule; ground track: x = longitude,
``map/<sat>/path``                    Points2D      y = -latitude (deg), dense like the 3-D view
``plots/focus/<name>/value|upper|     Scalars       the chosen satellite's tracked deviation and
lower``                                             its box limits (``RecordingMeta.boxes``)
``plots/burn_dv/<sat>``               Scalars       delta-v of each executed burn, m/s (points)
``plots/altitude/<sat>``              Scalars       altitude, km
``plots/along_track/<sat>``           Scalars       along-track deviation, m (NaN rows skipped)
``plots/dv_cum/<sat>``                Scalars       cumulative delta-v, m/s
``plots/dev/<name>/<sat>``            Scalars       any other ``dev_<name>`` column, its unit
``log/manoeuvres``, ``log/events``    TextLog       one entry per burn / event; WARN for refused
                                                    burns and faults
``formation/rtn/<chief>/<deputy>/*``  Points3D,     ``position``: deputy in the chief RTN frame as
                                      LineStrips3D  (R, T, N), m, dense (from the two dense tracks),
                                                    drawn latest-at (the deputy now); ``trail``:
                                                    segments; ``chief``: the origin, static
``formation/roe/<chief>/<deputy>/*``  Arrows2D,     ``de``, ``di``: the a de and a di vectors, m (y
                                      LineStrips2D  negated: up on screen); ``*_tips``: tip paths
``plots/formation/rn_sep/<c>/<d>``    Scalars       radial-normal separation, m; ``rn_limit``: limit
====================================  ============  ============================================

Time is one timeline, ``sim_time``, of kind timestamp: epoch + ``t_ns``, exact to the nanosecond.
Positions are in km because the 3-D view's camera, grid and point sizes work at Earth scale; Rerun stores
them as float32 in any unit, so their resolution is about 0.5 m at 7,000 km (relative 2**-24) either way.
The recording properties (``/__properties/keepsim``) hold the epoch, run name, Earth model and length
unit, so that :func:`read_rrd` can turn times back into ``t_ns``.

The 3-D and map views show each satellite's marker at the time cursor and, through per-entity overrides, a
sliding time window of one orbit period of its path segments and burns: the last orbit, without repeating
any point. Size budget (:mod:`sim.record.rerun.dense`): 150 bytes per dense point, 54 kB per dense
satellite-day at 240 s (measured 120 bytes, 43 kB); at most 200,000 dense points a recording, then only the
end of the run is dense (the bundled demo, 24 satellites over a year: 54 MB, its last 23 days dense).
The formation RTN trail is a line strip of
the last ``formation_trail_samples`` dense points (2 by default: segments, drawn over one orbit too).
The blueprint (:mod:`sim.record.rerun.blueprint`) depends on the use: fleet or formation.
Planes are coloured by the samples' ``plane`` column when there is one, else by grouping satellites whose
orbit normals (RAAN, inclination) at first sight agree within ``PLANE_TOLERANCE_DEG``.
"""

from __future__ import annotations

from sim.record.rerun.colours import plane_rgba
from sim.record.rerun.dense import BYTES_PER_POINT_BUDGET, BYTES_PER_SAT_DAY_BUDGET, dense_plan, dense_track
from sim.record.rerun.read import read_rrd
from sim.record.rerun.recorder import RerunRecorder, check_bind, find_viewer, write_rrd
from sim.record.rerun.schema import RecordingMeta

__all__ = [
    "BYTES_PER_POINT_BUDGET",
    "BYTES_PER_SAT_DAY_BUDGET",
    "RecordingMeta",
    "RerunRecorder",
    "check_bind",
    "dense_plan",
    "dense_track",
    "find_viewer",
    "plane_rgba",
    "read_rrd",
    "write_rrd",
]
