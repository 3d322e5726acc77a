"""``python -m sb3_maml.app.zoo``: the RL Baselines3 Zoo's training command line with ``maml_trpo``."""

from sb3_maml.app.zoo import main

if __name__ == "__main__":
    main()
