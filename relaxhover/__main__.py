"""``python -m relaxhover`` runs the console command."""

import sys

from .cli import main

sys.exit(main())
