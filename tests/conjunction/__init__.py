"""Tests of conjunction."""
