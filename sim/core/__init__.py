"""Floor 0, the foundation every other floor stands on: Earth constants named with their units
(:mod:`.constants`), the UTC epoch and the int64-nanosecond clock (:mod:`.time`), and every keepsim
exception (:mod:`.errors`). Imports nothing of the project."""
