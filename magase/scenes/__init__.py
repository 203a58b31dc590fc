"""Scenes (placeholder)."""
