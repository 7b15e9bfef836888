"""``python -m rover_pin`` runs the rover-pin command line."""

import sys

if __name__ == "__main__":
    from .processes import die_with_parent_from_env

    die_with_parent_from_env()  # a service job (or any child started with processes.child_env) dies with its parent
    from .cli import main

    sys.exit(main())
