"""The input schema: field tables (:mod:`.fields`), cross-field checks (:mod:`.checks`), value types and units
(:mod:`.types`). A namespace, not a family: the scenario loader and the sweep spec walk the tables of
:mod:`sim.io.schema.fields` directly, and every other input (propagate JSON, Pc case, revisit case) declares its
keys with the same :class:`~sim.io.schema.types.Field` / :class:`~sim.io.schema.types.Section` and the one unit
table :data:`~sim.io.schema.types.UNITS` (policy tables too, through :class:`policies.base.Param`)."""
