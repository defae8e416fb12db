"""Floor 8, constellation builders (Walker shells, sun-synchronous and repeat-ground-track orbits,
TerraSAR-X/TanDEM-X formations, debris populations) and the bundled scenarios in ``scenarios/``."""
