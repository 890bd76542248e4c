"""`bouncelab fit` (placeholder until its issue lands)."""

from bouncelab.errors import BounceLabError


def register(sub):
    p = sub.add_parser("fit", help="(not yet available)")
    p.set_defaults(func=run)


def run(args):
    raise BounceLabError("'fit' is not available yet")
