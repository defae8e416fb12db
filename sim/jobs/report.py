"""How a run's ``summary.json`` is printed: the per-satellite table and the totals line (``keepsim run``,
``keepsim demo``), and after them how many satellites ran out of propellant or re-entered (each one's row
ends with the day it happened)."""

from __future__ import annotations

#: The per-satellite table's columns: (summary key, header with unit, width, format). A column is printed
#: only when some satellite has a value for it (the deadband policy tracks no along-track deviation).
SUMMARY_COLUMNS = (("dv_total_mps", "dv (m/s)", 10, ".3f"), ("drag_dv_mps", "drag dv (m/s)", 15, ".3f"),
                   ("n_manoeuvres", "burns", 7, "d"), ("propellant_used_kg", "propellant (kg)", 17, ".3f"),
                   ("max_abs_dev_along_track_m", "max |along-track| (m)", 23, ".0f"),
                   ("time_in_box_fraction", "time in box", 13, ".3f"))


def cell(value, spec: str) -> str:
    """``value`` formatted with ``spec``, or ``-`` when the summary has none."""
    return "-" if value is None else format(value, spec)


def print_summary(summary: dict) -> None:
    """Print :func:`summary_lines` of a run's ``summary.json`` contents."""
    print("\n".join(summary_lines(summary)))


def summary_lines(summary: dict) -> list[str]:
    """The run summary as text lines: a header line, the per-satellite table (only the columns the policy
    fills, units in the header) and the totals."""
    t = summary["totals"]
    sats = summary["satellites"]
    cols = [c for c in SUMMARY_COLUMNS if any(s.get(c[0]) is not None for s in sats)]
    width = max([len("satellite")] + [len(str(s["id"])) for s in sats]) + 2
    lines = [f"{summary['scenario']}  policy={summary['policy']}  seed={summary['seed']}  "
             f"{cell(summary['duration_days'], '.1f')} days  wall {cell(summary['wall_time_s'], '.1f')} s",
             f"{'satellite':<{width}}" + "".join(f"{h:>{w}}" for _, h, w, _ in cols)]
    for s in sats:
        lines.append(f"{s['id']:<{width}}" + "".join(f"{cell(s.get(k), f):>{w}}" for k, _, w, f in cols)
                     + "".join(f"  {note}" for note in fate_notes(s)))
    lines.append(f"total dv {cell(t['dv_total_mps'], '.3f')} m/s, {cell(t['dv_per_sat_per_year_mps'], '.3f')} "
                 f"m/s per satellite per year ({cell(t.get('dv_corrected_per_sat_per_year_mps'), '.3f')} corrected "
                 f"for the change of the orbit over the run), {t['n_manoeuvres']} manoeuvres")
    lines += [line for line in (_count_line(t, "n_propellant_exhausted", "ran out of propellant (free drift "
                                            "afterwards, not kept by the policy)"),
                                _count_line(t, "n_reentered", "re-entered (box statistics over the time alive, the "
                                            "fall counted outside the box)")) if line]
    return lines


def fate_notes(sat: dict) -> list[str]:
    """What happened to a satellite beyond keeping (after its row): it ran dry (and drifted), it re-entered.

    A summary written before these keys existed says only ``reentered`` (True or False).
    """
    notes = []
    if sat.get("propellant_exhausted"):
        notes.append(f"ran dry day {cell(sat.get('propellant_exhausted_day'), '.2f')}, "
                     f"free drift {cell(sat.get('free_drift_days'), '.2f')} d")
    if sat.get("reentered"):
        day = sat.get("reentered_day")
        notes.append("reentered" if day is None else f"reentered day {day:.2f}")
    return notes


def _count_line(totals: dict, key: str, what: str) -> str | None:
    """``"<n> satellite(s) <what>"`` when the totals count some, else None."""
    n = int(totals.get(key) or 0)
    return f"{n} satellite{'s' if n != 1 else ''} {what}" if n else None
