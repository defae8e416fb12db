"""Tests of propagation."""
