"""The suite's unit-sized tolerances, in SI units: "agrees to a millimetre", "within one per cent", defined once.

A test comparing to a unit's worth imports the name from here (``assert err < ONE_MM``). A tolerance that
belongs to one check (a model's stated accuracy, a measured error with its margin) stays in its test module,
named after what it bounds, with the measurement or the reference in its comment.

For scale: a LEO position is ~7e6 m, so float64 rounding is ~1e-9 m and a round trip through frames, element
sets or file formats that is correct agrees to well under a millimetre; LEO speed is ~7.5e3 m/s (rounding
~1e-12 m/s).
"""

# -- lengths, m --------------------------------------------------------------------------------------------------
#: One micrometre: values that are written and read back (km <-> m in a text format) or linear terms that are
#: identical up to rounding.
ONE_UM = 1e-6
#: One millimetre: positions that must agree to rounding (conversions, interpolation at a node, round trips).
ONE_MM = 1e-3
#: One centimetre: positions from two integrations or two formulations of the same force.
ONE_CM = 1e-2
#: One metre: positions from two models of the same motion (a linear model against an exact one, a recording
#: stored as float32).
ONE_M = 1.0
#: One kilometre: orbit sizes from published tables (semi-major axes, altitudes).
ONE_KM = 1e3

# -- speeds, m/s -------------------------------------------------------------------------------------------------
#: One micrometre per second: velocities that must agree to rounding; delta-v totals of two solvers.
ONE_UM_PER_S = 1e-6
#: One millimetre per second: velocities after a conversion or a model change (TLE/SGP4 output, imported states).
ONE_MM_PER_S = 1e-3

# -- time, s -----------------------------------------------------------------------------------------------------
#: One millisecond: event times found by root finding (engine events, times of closest approach), local times
#: of the ascending node.
ONE_MS = 1e-3

# -- angles, rad -------------------------------------------------------------------------------------------------
#: One nanoradian: angles that must agree to rounding (about 7 mm along a LEO orbit).
ONE_NRAD = 1e-9

# -- fractions, dimensionless ------------------------------------------------------------------------------------
#: Relative agreement of a model with a numerical reference (the neglected terms are a few per mille).
ONE_PERCENT = 0.01
TWO_PERCENT = 0.02
THREE_PERCENT = 0.03
