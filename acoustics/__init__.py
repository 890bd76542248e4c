"""Recordings of bouncing balls: read, detect impacts, synthesise, measure."""
