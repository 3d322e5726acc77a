"""``python -m sb3_maml.app.cli``: the ``ml10-maml`` command."""

import sys

from sb3_maml.app.cli import main

if __name__ == "__main__":
    sys.exit(main())
