"""``python -m sb3_maml.cli``: the ``ml10-maml`` command."""

import sys

from sb3_maml.cli import main

if __name__ == "__main__":
    sys.exit(main())
