"""The input schema: field tables (:mod:`.fields`), cross-field checks (:mod:`.checks`), value types and units
(:mod:`.types`). A namespace, not a family: the scenario loader and the sweep spec walk the tables of
:mod:`sim.io.schema.fields` directly."""
