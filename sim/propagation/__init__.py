"""Floor 3, propagators: whole-fleet numerical integration (heyoka batch Taylor; :mod:`.fleet`) and the
semi-analytic mean-element path (:mod:`.mean`)."""
