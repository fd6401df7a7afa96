"""Renders of the held-out test views (`renders/test/`, `depth/test/`)."""
