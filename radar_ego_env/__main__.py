"""``python -m radar_ego_env``: the ``radar-ego`` command line."""

from __future__ import annotations

import sys

from radar_ego_env.cli import main

if __name__ == "__main__":
    sys.exit(main())
