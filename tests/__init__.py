"""keepsim test suite; subpackages mirror the source packages."""
