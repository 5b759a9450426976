"""`python -m hemp_env.analysis ...`: see `hemp_env.analysis.cli`."""

import sys

from hemp_env.analysis.cli import main

sys.exit(main())
