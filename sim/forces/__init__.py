"""Floor 2, force models: gravity (point mass and zonals), the atmospheres (:mod:`.atmosphere`) and solar
activity, solar radiation pressure and the Sun and Moon (:mod:`.third_body`)."""
