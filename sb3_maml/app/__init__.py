"""The paper-reproduction app over the library: the experiment and the study (``ml10-maml``), their reports,
videos, the RL Baselines3 Zoo launcher and the Hugging Face Hub. It imports the library; the library never imports
it (the import contract in setup.cfg)."""
