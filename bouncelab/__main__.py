import sys

from bouncelab.cli import main

if __name__ == "__main__":  # not on import (Sphinx's autosummary imports every module)
    sys.exit(main())
