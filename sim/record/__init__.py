"""Floor 6, the observers of a run: Parquet tables (:mod:`.parquet`), the summary (:mod:`.summary`) and its
energy-honest accounting (:mod:`.accounting`), the formation table (:mod:`.formation`) and the Rerun
recording (:mod:`.rerun`, the only importer of ``rerun``)."""
