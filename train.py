"""Train an agent to steer the hemp harvesting aggregate: `python train.py --help`.

A thin entry point; the logic lives in `agents.train`.
"""

import sys

from agents.train import main

if __name__ == "__main__":
    sys.exit(main())
