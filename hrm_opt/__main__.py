"""``python -m hrm_opt`` behaves like the ``hrm-opt`` command."""

import sys

from hrm_opt.apps.cli import main

sys.exit(main())
