"""Rerun blueprint: the viewer's layout of views for a keepsim recording, one layout per use.

``fleet`` (a constellation): the 3-D view (the Earth, each satellite's current position as a marker and its
last orbit as a line in its plane's colour, burns as white markers) above the ground-track map (the same
markers and lines); on the right, tabs of plots titled in words
with units: the chosen satellite's tracked deviations with their box limits, altitude, cumulative
delta-v, the burns, any other tracked deviation, and the manoeuvre and event log.

``formation`` (a chief/deputy pair): the deputy in the chief's RTN frame with its trail, the relative e-
and i-vectors as arrows in one 2-D view, and tabs with the radial-normal separation against its limit,
the burns, the formation errors and the log; the fleet views are in a second top-level tab.

``ground_track``: the map alone above the chosen satellite's deviation (for a screenshot or a small window).

The spatial views show each entity's latest value at the time cursor (the markers: one point per satellite,
the deputy's current point), except the entities overridden with a trail of one orbit period: the path
segments and burn markers of every satellite (``sats``) and the RTN trail of every pair. Rerun takes no
wildcards in override paths, so the blueprint names them one by one and is sent again when a satellite or
pair first appears.

Only views with data are made: a family of plots that the run does not have (the deadband policy tracks
no along-track deviation) has no tab.
"""

from __future__ import annotations

from collections.abc import Sequence

import rerun as rr
import rerun.blueprint as rrb

from sim.record.rerun.schema import TIMELINE, dev_title, entity_part

__all__ = ["LAYOUTS", "build_blueprint", "trail_entities"]

LAYOUTS = ("auto", "fleet", "formation", "ground_track")
_FAMILY_TITLES = {"altitude": "Altitude (km)", "along_track": "Along-track deviation (m)",
                  "dv_cum": "Cumulative delta-v (m/s)", "burn_dv": "Burns: delta-v of each (m/s)"}


def _whole_run() -> rrb.TimeAxis:
    """A time axis showing the whole run (not a window that follows the cursor)."""
    return rrb.TimeAxis(view_range=rrb.TimeRange(start=rrb.TimeRangeBoundary.infinite(),
                                                 end=rrb.TimeRangeBoundary.infinite()))


def _series(origin: str, name: str, legend: bool = False) -> rrb.TimeSeriesView:
    return rrb.TimeSeriesView(origin=origin, name=name, axis_x=_whole_run(),
                              plot_legend=rrb.PlotLegend(visible=legend, corner="LeftTop"))


def _trail(seconds: float) -> rrb.VisibleTimeRanges:
    """The last ``seconds`` up to the time cursor (an entity override)."""
    return rrb.VisibleTimeRanges(timeline=TIMELINE, end=rrb.TimeRangeBoundary.cursor_relative(),
                                 start=rrb.TimeRangeBoundary.cursor_relative(seconds=-float(seconds)))


def trail_entities(sats: Sequence[str],
                   pairs: Sequence[tuple[str, str]] = ()) -> tuple[list[str], list[str], list[str]]:
    """The entity paths drawn as a trail (the rest of a spatial view is latest-at): the 3-D view's path
    segments and burns, the map's path segments, the RTN view's trails."""
    parts = [entity_part(s) for s in sats]
    fleet = [f"/fleet/{p}/{kind}" for p in parts for kind in ("path", "burns")]
    ground = [f"/map/{p}/path" for p in parts]
    rtn = [f"/formation/rtn/{entity_part(c)}/{entity_part(d)}/trail" for c, d in pairs]
    return fleet, ground, rtn


def build_blueprint(dev_columns: Sequence[str] = (), with_formation: bool = False, *,
                    families: Sequence[str] = ("altitude", "along_track", "dv_cum"),
                    focus: str | None = None, focus_devs: Sequence[str] = (), with_burns: bool = False,
                    trail_s: float = 5700.0, layout: str = "auto", earth_fixed: bool = False,
                    pairs: Sequence[tuple[str, str]] = (), roe_extent_m: float | None = None,
                    boxed: Sequence[str] = (), sats: Sequence[str] = ()) -> rrb.Blueprint:
    """The layout for a recording (module docstring).

    Parameters
    ----------
    dev_columns : the ``dev_*`` sample columns plotted under ``plots/dev`` (one tab each).
    with_formation : there is formation data: ``layout="auto"`` picks ``formation``.
    families : the plotted families present (``altitude``, ``along_track``, ``dv_cum``).
    focus, focus_devs : the chosen satellite and its deviation columns plotted with limits.
    with_burns : there are burns (the burn tab).
    trail_s : how much of the past the 3-D and map views draw (an orbit period), s.
    layout : one of :data:`LAYOUTS`.
    earth_fixed : the 3-D view's frame is Earth-fixed (only its title changes).
    pairs : the formation pairs (chief, deputy), for the separation view's title.
    roe_extent_m : the largest relative e- or i-vector, m: the e/i view is framed to it.
    boxed : the deviations (``summary.json`` box keys) that have box limits.
    sats : the satellite ids: their path segments and burns are drawn over ``trail_s`` (module docstring).
    """
    if layout not in LAYOUTS:
        raise ValueError(f"layout: expected one of {LAYOUTS}, got {layout!r}")
    if layout == "auto":
        layout = "formation" if with_formation else "fleet"
    frame = "Earth-fixed" if earth_fixed else "inertial"
    eye = rrb.EyeControls3D(position=(9000.0, -13000.0, 7500.0), look_target=(0.0, 0.0, 0.0),
                            eye_up=(0.0, 0.0, 1.0))
    trail = _trail(trail_s)
    fleet_trails, ground_trails, rtn_trails = trail_entities(sats, pairs)
    fleet3d = rrb.Spatial3DView(origin="/", contents=["/earth/**", "/fleet/**"],
                                name=f"Fleet, {frame} frame (km): each satellite now and its last orbit, burns in "
                                "white", overrides=dict.fromkeys(fleet_trails, trail), background=[8, 10, 20],
                                eye_controls=eye, line_grid=rrb.LineGrid3D(visible=False))
    ground = rrb.Spatial2DView(origin="/map", name="Ground track: longitude (deg) against latitude (deg), "
                               "each satellite now and its last orbit", overrides=dict.fromkeys(ground_trails, trail),
                               background=[8, 10, 20],
                               visual_bounds=rrb.VisualBounds2D(x_range=[-205.0, 185.0], y_range=[-95.0, 108.0]))
    keys = [c[4:] if c.startswith("dev_") else c for c in focus_devs]
    focus_tabs = [_series(f"plots/focus/{entity_part(k)}", f"{focus}: {dev_title(c)}"
                          + (", with its box limits" if k in boxed else ""), legend=k in boxed)
                  for c, k in zip(focus_devs, keys, strict=True)]
    family_tabs = [_series(f"plots/{f}", _FAMILY_TITLES[f]) for f in families
                   if f in _FAMILY_TITLES and f != "burn_dv"]
    if with_burns:
        family_tabs.append(_series("plots/burn_dv", _FAMILY_TITLES["burn_dv"]))
    dev_tabs = [_series(f"plots/dev/{entity_part(c[4:])}", f"All satellites: {dev_title(c)}") for c in dev_columns]
    log = rrb.TextLogView(origin="log", name="Manoeuvres and events")
    if layout == "ground_track":
        body = rrb.Vertical(ground, *(focus_tabs[:1] or family_tabs[:1]), row_shares=[3.0, 2.0])
    elif layout == "fleet":
        body = rrb.Horizontal(rrb.Vertical(fleet3d, ground, row_shares=[3.0, 2.0]),
                              rrb.Tabs(*focus_tabs, *family_tabs, *dev_tabs, log), column_shares=[3.0, 2.0])
    else:
        names = ", ".join(f"{c}/{d}" for c, d in pairs) or "pair"
        extent = 1.3 * (roe_extent_m or 1000.0)
        # RTN axes x = R, y = T, z = N: seen from behind the chief (-T), radial up, normal to the right
        rtn_eye = rrb.EyeControls3D(position=(0.4 * extent, -2.0 * extent, 0.25 * extent), look_target=(0, 0, 0),
                                    eye_up=(1.0, 0.0, 0.0))
        rtn = rrb.Spatial3DView(origin="formation/rtn", name=f"Deputy in the chief's RTN frame (m), {names}: "
                                "now and the last orbit", background=[8, 10, 20],
                                overrides=dict.fromkeys(rtn_trails, trail),
                                eye_controls=rtn_eye, line_grid=rrb.LineGrid3D(visible=False))
        roe = rrb.Spatial2DView(origin="formation/roe", name="Relative e-vector a de (orange) and i-vector "
                                "a di (cyan), m; their tips since the start", background=[8, 10, 20],
                                visual_bounds=rrb.VisualBounds2D(x_range=[-extent, extent],
                                                                 y_range=[-extent, extent]))
        sep = _series("plots/formation", "Radial-normal separation over the next orbit (m), limit in red",
                      legend=True)
        formation = rrb.Horizontal(rrb.Vertical(rtn, roe, row_shares=[3.0, 2.0]),
                                   rrb.Tabs(sep, *focus_tabs, *family_tabs[::-1], *dev_tabs, log),
                                   column_shares=[3.0, 2.0], name="Formation")
        fleet = rrb.Horizontal(fleet3d, ground, name="Fleet")
        body = rrb.Tabs(formation, fleet)
    # "following": the cursor stays on the newest data, i.e. the end of a file or "now" in a live run
    return rrb.Blueprint(body, rrb.TimePanel(timeline=TIMELINE, play_state="following", state="collapsed"),
                         rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"))


def series_style(colour: int, name: str, *, width: float = 1.5) -> rr.SeriesLines:
    """The static style of one plotted line."""
    return rr.SeriesLines(colors=[colour], names=[name], widths=[width])
