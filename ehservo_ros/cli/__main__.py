"""Allow ``python -m ehservo_ros.cli``."""

import sys

from . import main

sys.exit(main())
