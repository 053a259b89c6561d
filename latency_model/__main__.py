"""``python -m latency_model`` is the ``latency-model`` command."""

import sys

from .cli import main

sys.exit(main())
