"""Floor 9, the decisions: the policy protocol, parameter tables and registry (:mod:`.base`), the OSQP
helper (:mod:`.qp`), station keeping (:mod:`.keeping`), formation keeping (:mod:`.formation`), orbit-plane
rotation (:mod:`.plane_rotation`) and collision avoidance (:mod:`.avoidance`). Policies read a
:class:`sim.engine.FleetView` and return plans; they never change the fleet."""
