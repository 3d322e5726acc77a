"""Sharing models on the Hugging Face Hub, on ``huggingface_hub`` directly (the ``hub`` extra). With a trained
``model`` and its run directory (a network and ``hf auth login`` for the last two lines)::

    from sb3_maml.app import hub
    hub.package(model, "runs/paper", "hub/maml-ml10")  # model.zip, config.json, results.json, video, card
    hub.push("hub/maml-ml10", "you/maml-trpo-ml10")
    model = hub.load_from_hub("you/maml-trpo-ml10", trust_remote_code=True)

``huggingface-sb3`` is not used: its 3.0 pins an old hub client and, with SB3 2.9, silently writes no video.

**Loading runs code.** An SB3 zip holds pickled Python objects, and unpickling one can run arbitrary code:
load only models from sources you trust. :func:`load_from_hub` refuses unless ``trust_remote_code=True``
(as the zoo's Hub integration requires ``TRUST_REMOTE_CODE=True``); the same holds for any
``MAMLTRPO.load`` and ``ml10-maml ... --resume`` of a file you did not make.
"""

from __future__ import annotations

import json
import logging
import shutil
from importlib import metadata
from pathlib import Path
from typing import Any

from sb3_maml.app.config import with_current_names
from sb3_maml.app.reporting.report import final_success
from sb3_maml.app.reporting.run_logs import RunLogs
from sb3_maml.app.run_directory import CONFIG, RESULTS, VIDEOS
from sb3_maml.common.files import write_json_atomic
from sb3_maml.maml_trpo import MAMLTRPO

logger = logging.getLogger(__name__)

MODEL_FILE = "model.zip"
VIDEO_FILE = "replay.mp4"
"""The name the Hub's model pages show a video under."""
VIDEO_FAMILY = "door-close"
TAGS = ("meta-reinforcement-learning", "ml10", "reinforcement-learning", "stable-baselines3", "maml", "metaworld")
EXTRA = "hub"
REWARD_VERSION = "v2"
"""Metaworld 3.1's default reward function (``metaworld.ML10`` passes no other)."""

PROTOCOL = (
    "Held-out success after adaptation: for each task, episodes_per_step episodes with the meta-trained policy, "
    "num_inner_steps policy-gradient steps of size inner_lr on them, then episodes_per_step episodes with the "
    "adapted policy; success = the fraction of those episodes with info['success'] at any step. Tasks are spread "
    "evenly over the 5 held-out families of Metaworld's ML10 split, goals hidden from the observation."
)


def _hub() -> Any:
    try:
        import huggingface_hub
    except ImportError as error:
        raise ImportError(f"the Hub functions need huggingface_hub: pip install 'ml10-maml[{EXTRA}]'") from error
    return huggingface_hub


def hub_results(run_dir: str | Path) -> dict[str, Any]:
    """What ``results.json`` of a Hub repo holds, from a run directory's logs.

    :raises FileNotFoundError: if ``run_dir`` is no run directory.
    """
    logs = RunLogs.read(Path(run_dir))
    ours = final_success(logs)
    config = with_current_names(logs.config.get("config", {}))
    last = logs.progress[-1] if logs.progress else {}
    return {
        "post_adaptation_success_percent": {
            "test": ours["test_families_percent"],
            "train": ours["train_families_percent"],
            "mean": ours["final_success_percent"],
        },
        "sources": ours["sources"],
        "protocol": PROTOCOL,
        "adaptation": {
            k: config.get(k) for k in ("num_inner_steps", "inner_lr", "episodes_per_task", "eval_episodes_per_step")
        },
        "episode_length": config.get("max_episode_steps"),
        "reward_version": REWARD_VERSION,
        "iterations": int(float(last["time/iterations"])) if last.get("time/iterations") else 0,
        "env_steps": int(float(last["time/total_timesteps"])) if last.get("time/total_timesteps") else 0,
        "seed": logs.config.get("seed"),
        "versions": logs.config.get("versions", {}),
    }


def model_card(results: dict[str, Any], repo_id: str = "<user>/<repo>", video: bool = True) -> str:
    """The repo's ``README.md``: Hub metadata (library, tags, metrics), results, usage and a safety note."""
    test = results["post_adaptation_success_percent"]["test"]
    mean = results["post_adaptation_success_percent"]["mean"]
    metrics = [("held-out success after adaptation (%)", mean["test"], "ML10-test-v0")] if "test" in mean else []
    metrics += [(f"{family} success after adaptation (%)", value, "ML10-test-v0") for family, value in test.items()]
    lines = ["---", "library_name: stable-baselines3", "tags:", *[f"- {t}" for t in TAGS], "model-index:"]
    lines += ["- name: MAML-TRPO", "  results:", "  - task:", "      type: reinforcement-learning"]
    lines += ["      name: meta-reinforcement-learning", "    dataset:", "      name: Meta-World ML10 (held-out)"]
    lines += ["      type: ML10-test-v0", "    metrics:"]
    for name, value, _ in metrics:
        lines += ["    - type: success_rate", f"      name: {name}", f"      value: {value:.1f}"]
    lines += ["---", ""]
    lines += [
        "# MAML-TRPO on Meta-World ML10",
        "",
        f"A MAML-TRPO policy meta-trained with [ml10-maml](https://arxiv.org/abs/1703.03400) on the 10 training "
        f"families of Meta-World ML10 ({results['iterations']} meta-iterations, {results['env_steps']:,} env steps, "
        f"seed {results['seed']}; episodes of {results['episode_length']} steps, Metaworld reward "
        f"{results['reward_version']}).",
        "",
    ]
    if video:
        lines += [f"Before and after adaptation on a held-out {VIDEO_FAMILY} task: `{VIDEO_FILE}`.", ""]
    lines += ["## Success after adaptation", "", "| family | success (%) |", "| --- | --- |"]
    lines += [f"| {family} | {value:.1f} |" for family, value in test.items()]
    if "test" in mean:
        lines += [f"| **held-out mean** | **{mean['test']:.1f}** |"]
    lines += ["", f"Protocol: {results['protocol']}", "", f"Sources: {json.dumps(results['sources'])}", ""]
    lines += [
        "## Usage",
        "",
        "```python",
        "from huggingface_hub import hf_hub_download",
        "from sb3_maml import MAMLTRPO",
        "",
        "# Loading unpickles Python objects, which can run code: load only models from sources you trust.",
        f'path = hf_hub_download("{repo_id}", "{MODEL_FILE}")',
        'model = MAMLTRPO.load(path, env="ML10-train-v0")',
        "```",
        "",
        f'or `sb3_maml.app.hub.load_from_hub("{repo_id}", trust_remote_code=True)`.',
        "",
        "`config.json` holds the training configuration, `results.json` the numbers above.",
        "",
    ]
    return "\n".join(lines)


def package(model: MAMLTRPO, run_dir: str | Path, repo_dir: str | Path, repo_id: str = "<user>/<repo>") -> Path:
    """Write what a Hub repo of ``model`` needs into ``repo_dir``.

    ``model.zip`` (the SB3 zip), ``config.json`` (the run's), ``results.json`` (post-adaptation success per
    family, the protocol, the episode length, the reward version; see :func:`hub_results`), ``replay.mp4``
    (the run's ``videos/door-close.mp4`` as made by ``reproduce`` or ``ml10-maml video``, if there is one;
    the other families' videos under ``videos/``) and ``README.md``, the model card.

    :param model: the model to share.
    :param run_dir: the run directory it was trained in (``ml10-maml train/reproduce --out``).
    :param repo_dir: the directory to write (created if missing).
    :param repo_id: the repo id the card's usage snippet names.
    :return: ``repo_dir``.
    :raises FileNotFoundError: if ``run_dir`` is no run directory.
    """
    run, repo = Path(run_dir), Path(repo_dir)
    # The model's own counts: it may be a checkpoint of a run that went on.
    results = hub_results(run) | {"iterations": model.iterations_done, "env_steps": model.num_timesteps}
    repo.mkdir(parents=True, exist_ok=True)
    model.save(repo / MODEL_FILE)
    config = json.loads((run / CONFIG).read_text()) if (run / CONFIG).is_file() else {}
    config["ml10_maml_version"] = metadata.version("ml10-maml")
    write_json_atomic(repo / CONFIG, config)
    write_json_atomic(repo / RESULTS, results)
    videos = sorted((run / VIDEOS).glob("*.mp4")) if (run / VIDEOS).is_dir() else []
    for video in videos:
        (repo / VIDEOS).mkdir(exist_ok=True)
        shutil.copyfile(video, repo / VIDEOS / video.name)
    chosen = next((v for v in videos if v.stem == VIDEO_FAMILY), videos[0] if videos else None)
    if chosen is not None:
        shutil.copyfile(chosen, repo / VIDEO_FILE)
    else:
        logger.warning("no video in %s/videos: make one with `ml10-maml video MODEL --family door-close`", run)
    (repo / "README.md").write_text(model_card(results, repo_id, video=chosen is not None))
    logger.info("packaged %s for the Hub in %s", run, repo)
    return repo


def push(repo_dir: str | Path, repo_id: str, private: bool = False, token: str | None = None) -> str:
    """Create ``repo_id`` on the Hub if needed and upload ``repo_dir`` to it; return the commit's URL.

    :param token: a Hub token (default: the one ``hf auth login`` stored, or ``HF_TOKEN``).
    """
    hub = _hub()
    folder = Path(repo_dir)
    if not (folder / MODEL_FILE).is_file():
        raise FileNotFoundError(f"{folder} holds no {MODEL_FILE}: make it with sb3_maml.app.hub.package first")
    api = hub.HfApi(token=token)
    api.create_repo(repo_id, repo_type="model", private=private, exist_ok=True)
    commit = api.upload_folder(repo_id=repo_id, folder_path=str(folder), commit_message="Upload MAML-TRPO (ml10-maml)")
    return str(commit.commit_url)


def load_from_hub(
    repo_id: str,
    *,
    trust_remote_code: bool = False,
    revision: str | None = None,
    env: Any = None,
    **load_kwargs: Any,
) -> MAMLTRPO:
    """Download ``model.zip`` of ``repo_id`` (or take it from the local cache) and load it.

    :param trust_remote_code: must be True: loading unpickles objects from the file, which can run code.
    :param revision: a branch, tag or commit of the repo.
    :param env: passed to :meth:`MAMLTRPO.load`.
    :raises PermissionError: without ``trust_remote_code=True``.
    """
    if trust_remote_code is not True:
        raise PermissionError(
            f"loading {repo_id} would unpickle Python objects from its {MODEL_FILE}, which can run arbitrary code: "
            "pass trust_remote_code=True only for a model from a source you trust"
        )
    path = _hub().hf_hub_download(repo_id, MODEL_FILE, revision=revision)
    return MAMLTRPO.load(path, env=env, **load_kwargs)
