"""Regenerate the goal-variation table that ml10_gym ships (run after a Metaworld upgrade).

    python scripts/make_goal_table.py --seed 0

It runs ``metaworld.ML10(seed=SEED)`` (about 10 s) and writes ``ml10_gym/data/``. The parity test
``tests/ml10_gym/test_tasks.py::test_goal_variations_match_metaworld`` checks the shipped file.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ml10_gym import tasks


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seed", type=int, default=0, help="benchmark seed passed to metaworld.ML10 (default 0)")
    args = parser.parse_args()
    path = Path(tasks.__file__).with_name("data") / tasks._table_filename(args.seed)
    tasks.write_goal_table(tasks.generate_goal_table(args.seed), path)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
