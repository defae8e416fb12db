"""Rerun blueprint: the viewer's default layout of views for a keepsim recording."""

from __future__ import annotations

from collections.abc import Sequence

import rerun as rr
import rerun.blueprint as rrb

from sim.record.rerun_schema import TIMELINE, _part

__all__ = ["build_blueprint"]


def build_blueprint(dev_columns: Sequence[str] = (), with_formation: bool = False) -> rrb.Blueprint:
    """Default layout: the inertial 3-D view on the left; time series and the text log on the right.

    Parameters
    ----------
    dev_columns : extra ``dev_*`` sample columns, one time-series view each.
    with_formation : add a third column: the RTN view, the e/i-vector view and the separation plot.
    """
    hidden = rrb.PlotLegend(visible=False)
    big_points = rr.Points3D.from_fields(radii=rr.Radius.ui_points(4.0))
    fleet = rrb.Spatial3DView(origin="/", contents=["/earth/**", "/fleet/**"], name="Fleet, inertial (km)",
                              defaults=[big_points])
    titles = (("altitude", "Altitude (km)"), ("along_track_dev", "Along-track deviation (m)"),
              ("dv_cum", "Cumulative delta-v (m/s)"))
    plots = [rrb.TimeSeriesView(origin=f"plots/{family}", name=name, plot_legend=hidden)
             for family, name in titles]
    plots += [rrb.TimeSeriesView(origin=f"plots/dev/{_part(c[4:])}", name=c, plot_legend=hidden)
              for c in dev_columns]
    plots.append(rrb.TextLogView(origin="log", name="Manoeuvres and events"))
    columns: list = [fleet, rrb.Vertical(*plots)]
    if with_formation:
        columns.append(rrb.Vertical(
            rrb.Spatial3DView(origin="formation/rtn", name="Deputy in chief RTN (m)", defaults=[big_points]),
            rrb.Spatial2DView(origin="formation/roe", name="a de (orange), a di (cyan), m"),
            rrb.TimeSeriesView(origin="plots/formation", name="Radial-normal separation (m)")))
    shares = [2.0, 1.0, 1.0][:len(columns)]
    # "following": the cursor stays on the newest data, i.e. the end of a file or "now" in a live run
    return rrb.Blueprint(rrb.Horizontal(*columns, column_shares=shares),
                         rrb.TimePanel(timeline=TIMELINE, play_state="following"))
