"""
CAIR in rl-zoo3: the zoo's own train / enjoy entry points with ``cair`` (and ``dqn_tamer``, ``deep_tamer``) in its
algorithm table, CAIR's optuna search space, and the hyperparameter files shipped with sb3-cair.

    python -m sb3_cair.train --algo cair --env RobotPushMulti-v0 -n 20000 --eval-freq 2000 --seed 1
    python -m sb3_cair.enjoy --algo cair --env RobotPushMulti-v0 -f logs/ --no-render

Every zoo flag keeps working; the only additions:

- ``--conf-file`` defaults to the shipped ``hyperparams/<algo>.yml`` when it has an entry for the env or the zoo
  has no file for the algorithm (``cair``); otherwise the zoo's own file (e.g. its tuned SAC entry for
  BipedalWalker-v3). It also accepts the name of a shipped file (``-conf cair_pg`` for ``hyperparams/cair_pg.yml``);
- ``env_wrapper`` entries (the teachers) are checked before training starts: an unknown dotted path or a
  keyword the wrapper does not take is a clear error;
- ``--save-freq`` takes kill-safe checkpoints, and ``--trained-agent <checkpoint>`` resumes from one; with
  ``--exact-resume`` the resumed run makes the same steps and evaluations as one that ran through, and
  ``--keep-checkpoints N`` keeps only the last N (see :mod:`sb3_cair._zoo_checkpoints`);
- ``--final-eval-episodes N`` evaluates the trained model once more on N episodes no periodic evaluation plays
  (each CAIR learner alone too) and writes ``final_evaluation.json`` beside it, success with a Wilson interval.
"""

from __future__ import annotations

import argparse
import importlib
import inspect
import os
import sys
from pathlib import Path
from typing import Any

import yaml

import sb3_cair  # noqa: F401  (registers the tasks)
from sb3_cair.cair import CAIR
from sb3_cair.cair.cair import HANDOVER_OPTIONS
from sb3_cair.experimental import HandoverCAIR
from sb3_cair.tamer import DQNTAMER, DeepTAMER

#: The hyperparameter files shipped with the package (the repository's top-level hyperparams/ points here).
HYPERPARAMS_DIR = Path(__file__).parent / "hyperparams"

TEACH_PARAMS = (
    "kappa",
    "teach_learning_rate",
    "teach_ent_coef",
    "one_minus_teach_gamma",
    "teach_bc_coef",
)


def sample_cair_params(trial: Any, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """
    CAIR's optuna search space: the zoo's SAC space plus the trust cap, the Teach learner's settings and the pull of
    Teach towards approved actions (``teach_bc_coef``). Not the Q-filter (``trust_filter``): against an actor trained on
    the same critic it sets the trust to 0, so a search that samples it searches SAC.
    """
    from rl_zoo3.hyperparams_opt import sample_sac_params

    hyperparams = sample_sac_params(trial, n_actions, n_envs, additional_args)
    sampled = {
        "kappa": trial.suggest_float("kappa", 0.1, 1.0),
        "teach_learning_rate": trial.suggest_float("teach_learning_rate", 1e-5, 2e-3, log=True),
        "teach_ent_coef": trial.suggest_float("teach_ent_coef", 0.01, 1.0, log=True),
        "one_minus_teach_gamma": trial.suggest_float("one_minus_teach_gamma", 0.0001, 0.1, log=True),
        "teach_bc_coef": trial.suggest_categorical("teach_bc_coef", [0.0, 0.1, 0.4, 1.0]),
    }
    trial.set_user_attr("teach_gamma", 1 - sampled["one_minus_teach_gamma"])
    hyperparams.update(_convert_teach_params(sampled))
    return hyperparams


def _convert_teach_params(sampled: dict[str, Any]) -> dict[str, Any]:
    converted = {k: v for k, v in sampled.items() if k in TEACH_PARAMS and k != "one_minus_teach_gamma"}
    if "one_minus_teach_gamma" in sampled:
        converted["teach_gamma"] = 1 - sampled["one_minus_teach_gamma"]
    return converted


def convert_cair_params(sampled_params: dict[str, Any]) -> dict[str, Any]:
    """Turn a finished trial's raw parameters into CAIR hyperparameters (the zoo's ``--trial-id``)."""
    from rl_zoo3.hyperparams_opt import convert_offpolicy_params

    hyperparams = convert_offpolicy_params({k: v for k, v in sampled_params.items() if k not in TEACH_PARAMS})
    hyperparams.update(_convert_teach_params(sampled_params))
    return hyperparams


#: The package's algorithms under their zoo names (``--algo``); ``cair_handover`` is CAIR with the hand-over options
#: that lost (:mod:`sb3_cair.experimental`), read from CAIR's files.
ALGORITHMS: dict[str, Any] = {"cair": CAIR, "cair_handover": HandoverCAIR, "dqn_tamer": DQNTAMER, "deep_tamer": DeepTAMER}
#: The shipped file an algorithm's entries default to, where it is not ``<algo>.yml``
CONF_OF = {"cair_handover": "cair"}


def register_cair() -> None:
    """Add ``cair``, ``cair_handover``, ``dqn_tamer`` and ``deep_tamer`` to rl-zoo3's algorithm table, and CAIR to
    its optuna samplers (idempotent)."""
    from rl_zoo3 import hyperparams_opt, utils

    utils.ALGOS.update(ALGORITHMS)  # the train, enjoy and exp_manager modules share this dict
    hyperparams_opt.HYPERPARAMS_SAMPLER["cair"] = sample_cair_params
    hyperparams_opt.HYPERPARAMS_CONVERTER["cair"] = convert_cair_params


def env_key(env_id: str) -> str:
    """The key of ``env_id``'s entry in a hyperparameter file (as rl-zoo3 names it)."""
    from huggingface_sb3 import EnvironmentName

    return EnvironmentName(env_id).gym_id


def load_yaml(path: Path) -> dict[str, Any]:
    """A hyperparameter file's entries (ValueError for a file that is not a YAML mapping)."""
    try:
        with open(path) as f:
            data = yaml.safe_load(f)
    except yaml.YAMLError as error:
        raise ValueError(f"{path} is not valid YAML: {error}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path} must map env ids to hyperparameters, got {type(data).__name__}.")
    return data


def resolve_conf_file(algo: str, env_id: str, conf_file: str | None) -> str | None:
    """
    The hyperparameter file to use: ``conf_file`` if it is a path; a shipped file if ``conf_file`` names one
    (``cair_pg`` or ``cair_pg.yml``); with no ``conf_file``, the shipped ``<algo>.yml`` if it has an entry for
    ``env_id``, else ``None`` (the zoo's own file).
    """
    if conf_file is not None:
        shipped = HYPERPARAMS_DIR / (conf_file if conf_file.endswith((".yml", ".yaml")) else conf_file + ".yml")
        if os.path.exists(conf_file):
            return conf_file
        if shipped.exists():
            return str(shipped)
        if os.sep in conf_file or "." in Path(conf_file).stem:
            return conf_file  # a path the zoo will report missing, or a Python module it imports
        available = sorted(p.stem for p in HYPERPARAMS_DIR.glob("*.yml"))
        raise ValueError(f"No hyperparameter file {conf_file!r}: give a path or one of the shipped files {available}.")
    shipped = HYPERPARAMS_DIR / f"{CONF_OF.get(algo, algo)}.yml"
    if not shipped.exists():
        return None
    import rl_zoo3

    zoo_has_algo = (Path(rl_zoo3.__file__).parent / "hyperparams" / f"{algo}.yml").exists()
    if env_key(env_id) in load_yaml(shipped) or not zoo_has_algo:
        return str(shipped)
    return None


def _import_object(dotted: str) -> Any:
    module_name, _, name = dotted.rpartition(".")
    try:
        module = importlib.import_module(module_name)
        return getattr(module, name)
    except (ImportError, AttributeError, ValueError):
        raise ValueError(
            f"env_wrapper {dotted!r} cannot be imported: check the dotted path (teachers live in sb3_cair.teachers, "
            "e.g. sb3_cair.teachers.PushTeacher)."
        ) from None


def check_env_wrappers(conf_file: str, env_id: str) -> None:
    """Check the ``env_wrapper`` entries of ``env_id`` in ``conf_file``: importable, and their kwargs accepted."""
    if not conf_file.endswith((".yml", ".yaml")) or not os.path.exists(conf_file):
        return
    entry = load_yaml(Path(conf_file)).get(env_key(env_id))
    if not isinstance(entry, dict) or entry.get("env_wrapper") is None:
        return
    wrappers = entry["env_wrapper"] if isinstance(entry["env_wrapper"], list) else [entry["env_wrapper"]]
    for wrapper in wrappers:
        if isinstance(wrapper, dict):
            if len(wrapper) != 1:
                raise ValueError(f"Each env_wrapper item is a dotted path or {{path: {{kwargs}}}}, got {wrapper!r}.")
            ((dotted, kwargs),) = wrapper.items()
        else:
            dotted, kwargs = wrapper, {}
        wrapper_class = _import_object(str(dotted))
        try:
            inspect.signature(wrapper_class).bind(None, **(kwargs or {}))
        except TypeError as error:
            raise ValueError(
                f"env_wrapper {dotted} in {conf_file} [{env_id}]: bad keyword arguments {kwargs!r} ({error})."
            ) from None


def check_handover_options(algo: str, conf_file: str | None, env_id: str, params: list[str]) -> None:
    """``--algo cair`` with an option that left CAIR (``-params`` or the entry): a clear error saying where it went."""
    if algo != "cair":
        return
    entry = load_yaml(Path(conf_file)).get(env_key(env_id)) if conf_file and conf_file.endswith((".yml", ".yaml")) else None
    given = [p.split(":", 1)[0] for p in params] + (list(entry) if isinstance(entry, dict) else [])
    moved = [name for name in dict.fromkeys(given) if name in HANDOVER_OPTIONS]
    if moved:
        raise ValueError(
            f"{', '.join(moved)} lost in the benchmarks and left CAIR: train with --algo cair_handover (the same "
            "entries; sb3_cair.experimental.HandoverCAIR) to use them."
        )


def _prepare_argv(argv: list[str], check_wrappers: bool) -> list[str]:
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--algo", default="ppo")
    parser.add_argument("--env", default="CartPole-v1")
    parser.add_argument("-conf", "--conf-file", default=None)
    parser.add_argument("-params", "--hyperparams", nargs="+", default=[])
    known, _ = parser.parse_known_args(argv)
    conf_file = resolve_conf_file(known.algo, known.env, known.conf_file)
    argv = list(argv)
    if conf_file is not None:
        if known.conf_file is None:
            argv += ["--conf-file", conf_file]
        else:
            flag = "--conf-file" if "--conf-file" in argv else "-conf"
            argv[argv.index(flag) + 1] = conf_file
        if check_wrappers:
            check_env_wrappers(conf_file, known.env)
    if check_wrappers:
        check_handover_options(known.algo, conf_file, known.env, known.hyperparams)
    return argv


def train(argv: list[str] | None = None) -> None:
    """The zoo's ``train`` with CAIR registered (reads ``argv``, default ``sys.argv[1:]``)."""
    register_cair()
    import rl_zoo3.train as zoo_train_module

    from sb3_cair._zoo_checkpoints import CheckpointingExperimentManager

    # --save-freq takes kill-safe checkpoints (with the replay buffers under --save-replay-buffer), and
    # --trained-agent <one of them> resumes the run (see sb3_cair._zoo_checkpoints).
    given = list(sys.argv[1:] if argv is None else argv)
    ours = argparse.ArgumentParser(prog="sb3_cair.train", add_help=False, allow_abbrev=False)
    ours.add_argument("--exact-resume", action="store_true")
    ours.add_argument("--keep-checkpoints", type=int, default=None)
    ours.add_argument("--final-eval-episodes", type=int, default=0)
    options, rest = ours.parse_known_args(given)
    if options.keep_checkpoints is not None and options.keep_checkpoints < 1:
        ours.error(f"--keep-checkpoints must be at least 1 (or left out to keep all), got {options.keep_checkpoints}")
    if options.final_eval_episodes < 0:
        ours.error(f"--final-eval-episodes must be 0 (none) or more, got {options.final_eval_episodes}")
    manager = type(
        "CheckpointingExperimentManager",
        (CheckpointingExperimentManager,),
        {
            "exact_resume": options.exact_resume,
            "keep_checkpoints": options.keep_checkpoints,
            "final_eval_episodes": options.final_eval_episodes,
        },
    )
    zoo_train_module.ExperimentManager = manager  # type: ignore[misc, assignment]
    sys.argv = [sys.argv[0], *_prepare_argv(rest, check_wrappers=True)]
    zoo_train_module.train()


def _to_enjoy(name: str) -> type:
    """``ALGORITHMS[name]`` whose ``load`` sets both its buffers (the reward learner's and the feedback buffer) to one
    transition unless told otherwise: the zoo's ``enjoy`` shrinks the replay buffer only for its own off-policy
    algorithms, and a model that only acts needs neither."""
    algo = ALGORITHMS[name]
    sizes = ("buffer_size", algo.feedback_buffer_name + "_size")  # teach_buffer_size, h_buffer_size

    def load(cls, path, env=None, device="auto", custom_objects=None, print_system_info=False, force_reset=True, **kwargs):  # type: ignore[no-untyped-def]
        for size in sizes:
            kwargs.setdefault(size, 1)
        return algo.load(path, env, device, custom_objects, print_system_info, force_reset, **kwargs)

    return type(algo.__name__, (algo,), {"load": classmethod(load), "__doc__": algo.__doc__})


def _register_to_act(argv: list[str] | None) -> None:
    """For the zoo's scripts that only act (enjoy, record_video): the package's algorithms with one-transition
    buffers in the zoo's table, and ``sys.argv`` set to ``argv``."""
    register_cair()
    from rl_zoo3 import utils

    utils.ALGOS.update({name: _to_enjoy(name) for name in ALGORITHMS})
    sys.argv = [sys.argv[0], *(sys.argv[1:] if argv is None else argv)]


def enjoy(argv: list[str] | None = None) -> None:
    """The zoo's ``enjoy`` with CAIR registered (it reads the hyperparameters saved with the run)."""
    from rl_zoo3.enjoy import enjoy as zoo_enjoy

    _register_to_act(argv)
    zoo_enjoy()


def record_video(argv: list[str] | None = None) -> None:
    """
    The zoo's ``record_video`` with the package's algorithms and tasks registered (headless: MUJOCO_GL=egl), and
    one option of its own: ``--gif PATH`` also writes the video as an animated GIF (every second frame, at most
    320 pixels wide), for a README or a slide. Without ``-o`` the video goes to ``videos/`` in the current folder:
    the zoo's own default is a folder inside the model's, which for the shipped agents is inside ``trained/``.
    """
    import glob
    import runpy
    import time

    os.environ.setdefault("MUJOCO_GL", "egl")
    args = list(sys.argv[1:] if argv is None else argv)
    gif = None
    if "--gif" in args:
        at = args.index("--gif")
        if at + 1 >= len(args) or args[at + 1].startswith("-"):
            raise SystemExit("record_video: --gif takes the path of the GIF to write, e.g. --gif walker.gif")
        gif = args[at + 1]
        del args[at : at + 2]
    if "-o" not in args and "--output-folder" not in args:
        args += ["-o", "videos"]
        print("record_video: writing the video to videos/ (-o sets another folder)")
    started = time.time()
    _register_to_act(args)
    runpy.run_module("rl_zoo3.record_video", run_name="__main__", alter_sys=False)
    if gif is not None:
        flag = "-o" if "-o" in args else "--output-folder"
        where = args[args.index(flag) + 1]
        videos = [p for p in glob.glob(os.path.join(where, "**", "*.mp4"), recursive=True) if os.path.getmtime(p) >= started]
        if not videos:
            raise SystemExit(f"record_video: no video was written under {where!r} to make {gif!r} from.")
        video_to_gif(max(videos, key=os.path.getmtime), gif)
        print(f"Saved {gif}")


def video_to_gif(video: str, gif: str, every: int = 2, max_width: int = 320, fps: float | None = None) -> None:
    """Write an mp4 as an animated GIF: every ``every``-th frame, at most ``max_width`` pixels wide, looping."""
    import imageio
    from PIL import Image

    reader: Any = imageio.get_reader(video)
    rate = fps or reader.get_meta_data().get("fps", 30)
    frames = []
    for index, frame in enumerate(reader):
        if index % every == 0:
            image = Image.fromarray(frame)
            if image.width > max_width:
                image = image.resize((max_width, round(image.height * max_width / image.width)), Image.Resampling.BILINEAR)
            frames.append(image.convert("P", palette=Image.Palette.ADAPTIVE))
    reader.close()
    if not frames:
        raise ValueError(f"{video!r} has no frames.")
    frames[0].save(gif, save_all=True, append_images=frames[1:], duration=round(1000 * every / rate), loop=0)
