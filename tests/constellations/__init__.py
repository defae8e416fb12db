"""Tests of constellations."""
