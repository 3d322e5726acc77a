"""Check or regenerate the goal-variation tables that ml10_gym ships (run after a Metaworld upgrade).

    python scripts/make_goal_table.py --check     # does this Metaworld make the shipped tables?
    python scripts/make_goal_table.py --write     # ship the tables this Metaworld makes

Each runs ``metaworld.ML10(seed=SEED)`` for every seed of ``ml10_gym.tasks.PACKAGED_TABLES`` (about 10 s each).
With ``--check``, a Metaworld that makes the same tables can be added to ``PACKAGED_FOR`` (the script says so);
one that makes others needs ``--write`` and ``PACKAGED_FOR`` set to it alone. The parity test
``tests/ml10_gym/test_tasks.py::test_goal_variations_match_metaworld`` checks the shipped table against the
installed Metaworld, and ``test_the_packaged_table_serves_the_installed_metaworld`` that it is used.
"""

from __future__ import annotations

import argparse
import sys
from importlib import metadata

import numpy as np

from ml10_gym import tasks


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    what = parser.add_mutually_exclusive_group(required=True)
    what.add_argument("--check", action="store_true", help="compare the shipped tables with this Metaworld's")
    what.add_argument("--write", action="store_true", help="write this Metaworld's tables over the shipped ones")
    args = parser.parse_args()
    version = metadata.version("metaworld")
    same = True
    for seed, path in tasks.PACKAGED_TABLES.items():
        table = tasks.generate_goal_table(seed)
        if args.write:
            tasks.write_goal_table(table, path)
            print(f"wrote {path} (metaworld {version}, seed {seed}); set PACKAGED_FOR to ({version!r},)")
            continue
        shipped = tasks.load_goal_table(path)
        equal = shipped.keys() == table.keys() and all(np.array_equal(shipped[f], table[f]) for f in table)
        same = same and equal
        print(f"seed {seed}: metaworld {version} makes {'the same table as' if equal else 'another table than'} {path}")
    if args.check:
        listed = version in tasks.PACKAGED_FOR
        print(f"metaworld {version} is {'' if listed else 'not '}in PACKAGED_FOR {tasks.PACKAGED_FOR}")
        if same and not listed:
            print(f"add {version!r} to ml10_gym.tasks.PACKAGED_FOR")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
