"""Mechanics of one impact and its statistics (imports neither ``acoustics`` nor ``dsmc``)."""
