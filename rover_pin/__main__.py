"""``python -m rover_pin`` runs the rover-pin command line."""

import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
