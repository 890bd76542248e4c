"""The Python API behind :mod:`bouncelab`: one private module per command.

Each module ``bouncelab._api.<command>`` defines the function ``<command>`` (and its
result and settings types, listed in the module's ``__all__``); :mod:`bouncelab`
re-exports them lazily. The command-line tool (:mod:`bouncelab.commands`) only parses
arguments, calls these functions and writes files.
"""
