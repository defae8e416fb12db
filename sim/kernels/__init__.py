"""Floor 1, pure array kernels (numpy/scipy only, no state): orbital elements and their conversions
(:mod:`.elements`), osculating <-> mean elements (:mod:`.mean_elements`), the secular rates of the mean
elements, first-order J2 and the run's zonal theory (:mod:`.secular`: the one home of the J2 rates), the mean
Sun and the local time of the node (:mod:`.sun`), rotations between EME2000, true of date and TEME
(:mod:`.rotations`), RTN and Earth-fixed frames (:mod:`.frames`), the linearised equations of relative motion
(:mod:`.linear`), relative orbital elements (:mod:`.roe`), the Earth's shadow (:mod:`.shadow`), ground
stations (:mod:`.stations`), injection biases (:mod:`.injection`) and the one-row-or-rows shape convention
(:mod:`.shapes`)."""
