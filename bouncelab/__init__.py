"""bouncelab: the coefficient of restitution from the sound of a bouncing ball.

The import packages are ``model`` (one impact and its statistics), ``acoustics``
(recordings: read, detect, synthesise, measure) and ``dsmc`` (many particles
cooling). This package holds only what glues them: the command-line tool, the
scene files, the archive runner (:mod:`bouncelab.archive`: many recordings in parallel,
resumable, one table) and the shared error types.
"""

__version__ = "0.1.0"
