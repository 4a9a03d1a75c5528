"""
The benchmark matrix as data: rows (an algorithm and teacher on a task, as a zoo command), budgets (steps and the
evaluation schedule) and profiles (which rows, seeds and budgets run together, into which results folder).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Row:
    """One line of the matrix: an algorithm (and teacher) on a task, as a zoo command."""

    task: str  # "rpm" (Robot Push Multi, reading A), "rpmb" (reading B) or "bw"
    name: str
    algo: str
    env_id: str
    conf: str | None  # a shipped hyperparameter file by name, or None for the default
    params: tuple[str, ...] = ()  # hyperparameter overrides (zoo -params key:value), for settings of the ablation


# The CAIR rows run the shipped settings (hyperparams/cair.yml, chosen by the learner study, RESULTS.md section 7).
ROWS = [
    Row("rpm", "cair-push", "cair", "RobotPushMulti-v0", "cair"),
    Row("rpm", "cair-pg", "cair", "RobotPushMulti-v0", "cair_pg"),
    Row("rpm", "sac", "sac", "RobotPushMulti-v0", "sac"),
    Row("rpm", "td3", "td3", "RobotPushMulti-v0", "td3"),
    Row("rpm", "sac-her", "sac", "RobotPushMultiGoal-v0", "sac"),
    Row("rpm", "sac-her-6envs", "sac", "RobotPushMultiGoal-v0", "sac_her6"),
    Row("bw", "cair-seeable", "cair", "BipedalWalker-v3", "cair"),
    Row("bw", "sac", "sac", "BipedalWalker-v3", None),  # the zoo's tuned entry
    Row("bw", "td3", "td3", "BipedalWalker-v3", None),  # the zoo's tuned entry
]

# Reading B of Robot Push Multi (the issue "Robot Push Multi as the paper may have run it"): the episode ends when the
# ball reaches a goal (RobotPushMultiReach*-v0); every row of reading A, plus CAIR with the goal-push teacher, a
# person's rule beyond the paper (hyperparams/cair_goalpush.yml). Task key "rpmb": its own reading, its own rows.
READING_B_ROWS = [
    Row("rpmb", "cair-push", "cair", "RobotPushMultiReach-v0", "cair"),
    Row("rpmb", "cair-pg", "cair", "RobotPushMultiReach-v0", "cair_pg"),
    Row("rpmb", "cair-goalpush", "cair", "RobotPushMultiReach-v0", "cair_goalpush"),
    Row("rpmb", "sac", "sac", "RobotPushMultiReach-v0", "sac"),
    Row("rpmb", "td3", "td3", "RobotPushMultiReach-v0", "td3"),
    Row("rpmb", "sac-her", "sac", "RobotPushMultiReachGoal-v0", "sac"),
    Row("rpmb", "sac-her-6envs", "sac", "RobotPushMultiReachGoal-v0", "sac_her6"),
]
# The goal-push teacher on reading A, beside the rows of reading A's quick and long profiles.
GOALPUSH_A_ROW = Row("rpm", "cair-goalpush", "cair", "RobotPushMulti-v0", "cair_goalpush")

# The paper's setting, as shipped before the learner study (hyperparams/cair_paper.yml; P+G without the pull).
PAPER_ROWS = [
    Row("rpm", "cair-push-paper", "cair", "RobotPushMulti-v0", "cair_paper"),
    Row("rpm", "cair-pg-paper", "cair", "RobotPushMulti-v0", "cair_pg", ("teach_bc_coef:0.0",)),
    Row("bw", "cair-seeable-paper", "cair", "BipedalWalker-v3", "cair_paper"),
]

NORMALIZE_OBS = "normalize:dict(norm_obs=True, norm_reward=False)"

# Settings of the learner study (the issue "CAIR learns faster than SAC, TD3 and HER"): the paper's setting with
# one option changed (the ones the study chose are now the shipped rows above: cair-push and cair-pg were
# cair-push-bc and cair-pg-bc, cair-seeable was cair-seeable-nosde). Not in the quick profile's default rows; run
# them into its folder with --only, so that they sit beside its baselines (same seeds, steps, evaluations):
#   python benchmarks/run.py quick --only bw/cair-seeable-qfilter bw/cair-seeable-bc
ABLATION_ROWS = [
    Row("bw", "cair-seeable-qfilter", "cair_handover", "BipedalWalker-v3", "cair_paper", ("trust_filter:'q'",)),
    Row("bw", "cair-seeable-bc", "cair", "BipedalWalker-v3", "cair_paper", ("teach_bc_coef:0.4",)),
    Row("rpm", "cair-push-entauto", "cair", "RobotPushMulti-v0", "cair_paper", ("teach_ent_coef:'auto'",)),
    Row("rpm", "cair-push-qfilter", "cair_handover", "RobotPushMulti-v0", "cair_paper", ("trust_filter:'q'",)),
    Row("rpm", "cair-pg-entauto", "cair", "RobotPushMulti-v0", "cair_pg", ("teach_bc_coef:0.0", "teach_ent_coef:'auto'")),
    # The diagnosis of cair-pg (then cair-pg-bc; seed 0) found Teach's actor alone better than the blend (Env's
    # actor has learned nothing at 20k steps and pulls the blend away): the same with full trust allowed.
    Row("rpm", "cair-pg-bc-kappa1", "cair", "RobotPushMulti-v0", "cair_pg", ("kappa:1.0",)),
    # Observations normalized (VecNormalize, rewards left alone), as the zoo's Fetch entries do: for every row alike.
    *[
        Row("rpm", f"{name}-norm", algo, env_id, conf, (NORMALIZE_OBS,))
        for name, algo, env_id, conf in [
            ("cair-push", "cair", "RobotPushMulti-v0", "cair"),
            ("cair-pg", "cair", "RobotPushMulti-v0", "cair_pg"),
            ("sac", "sac", "RobotPushMulti-v0", "sac"),
            ("td3", "td3", "RobotPushMulti-v0", "td3"),
            ("sac-her", "sac", "RobotPushMultiGoal-v0", "sac"),
            ("sac-her-6envs", "sac", "RobotPushMultiGoal-v0", "sac_her6"),
        ]
    ],
]


# Imperfect teachers on BipedalWalker-v3 (the issue "Nothing lost, nothing broken"): the shipped CAIR entry with
# the seeable teacher wrapped in NoisyFeedback (a share of the signals flipped) or SparseFeedback (feedback on a
# share of the steps). The teacher's rule itself is unchanged.
def _seeable_with(modifier: str, **kwargs: float) -> str:
    wrapper = ["sb3_cair.teachers.SeeableTeacher", {f"sb3_cair.teachers.{modifier}": kwargs}]
    return f"env_wrapper:{wrapper!r}"


NOISE_ROWS = [
    Row("bw", f"cair-seeable-{label}{int(p * 100)}", "cair", "BipedalWalker-v3", "cair",
        (_seeable_with(modifier, **{arg: p}),))
    for label, modifier, arg, shares in [("flip", "NoisyFeedback", "flip_prob", (0.1, 0.2, 0.3)),
                                        ("sparse", "SparseFeedback", "prob", (0.3, 0.1))]
    for p in shares
]  # fmt: skip

# The paper's Figure 2a (the issue "DQN-TAMER and Deep TAMER on a discretized Robot Push Multi"): Robot Push Multi
# with discrete actions (RobotPushMultiDiscrete-v0, 17 actions), plain DQN, DQN-TAMER with the perfect oracle at a
# person's rate (10% of the steps), on every step ("TAMER Superhuman") and with P+G, and Deep TAMER with the oracle.
# Same task key as the continuous rows (same budget, evaluations, seeds), so CAIR's rows sit beside them.
TAMER_ROWS = [
    Row("rpm", "dqn", "dqn", "RobotPushMultiDiscrete-v0", "dqn"),
    Row("rpm", "dqn-tamer", "dqn_tamer", "RobotPushMultiDiscrete-v0", "dqn_tamer"),
    Row("rpm", "dqn-tamer-superhuman", "dqn_tamer", "RobotPushMultiDiscrete-v0", "dqn_tamer_superhuman"),
    Row("rpm", "dqn-tamer-pg", "dqn_tamer", "RobotPushMultiDiscrete-v0", "dqn_tamer_pg"),
    Row("rpm", "deep-tamer", "deep_tamer", "RobotPushMultiDiscrete-v0", "deep_tamer"),
]

# The same on reading B (RobotPushMultiReachDiscrete-v0), and DQN-TAMER / Deep TAMER with the three options beyond
# the paper (sb3_cair.tamer: H's inputs standardized, H on Q's scale, H acting from the first step; Deep TAMER has
# no Q, so not the second).
TAMER_OPTIONS = ("h_standardize_inputs:True", "h_scale:'q'", "h_from_start:True")
READING_B_TAMER_ROWS = [
    *[Row("rpmb", r.name, r.algo, "RobotPushMultiReachDiscrete-v0", r.conf) for r in TAMER_ROWS],
    *[Row("rpmb", f"{r.name}-options", r.algo, "RobotPushMultiReachDiscrete-v0", r.conf,
          TAMER_OPTIONS if r.algo == "dqn_tamer" else (TAMER_OPTIONS[0], TAMER_OPTIONS[2]))
      for r in TAMER_ROWS if r.algo != "dqn"],
    # the paper's perfect oracle is a trained agent: the distilled network shipped in sb3_cair/teachers/data, its
    # action mapped to the nearest table entry, at a person's rate and on every step
    Row("rpmb", "dqn-tamer-distilled", "dqn_tamer", "RobotPushMultiReachDiscrete-v0", "dqn_tamer_distilled"),
    Row("rpmb", "dqn-tamer-distilled-superhuman", "dqn_tamer", "RobotPushMultiReachDiscrete-v0",
        "dqn_tamer_distilled_superhuman"),
]  # fmt: skip

# CAIR handing control to Env (issue 24), each mechanism alone on the shipped CAIR entry: the soft Q-filter,
# Policy Shaping's consistency, HER relabelling for Env (the Dict variant, hyperparams/cair_her.yml) and n-step
# returns for Env; on reading B (where CAIR learns) and on BipedalWalker-v3.
HANDOVER_ROWS = [
    Row("rpmb", "cair-push-softq", "cair_handover", "RobotPushMultiReach-v0", "cair", ("trust_filter:'soft_q'",)),
    Row("rpmb", "cair-push-consistency", "cair_handover", "RobotPushMultiReach-v0", "cair", ("consistency_prior:100",)),
    Row("rpmb", "cair-push-her", "cair", "RobotPushMultiReachGoal-v0", "cair_her"),
    Row("rpmb", "cair-push-nstep3", "cair", "RobotPushMultiReach-v0", "cair", ("n_steps:3",)),
    Row("bw", "cair-seeable-softq", "cair_handover", "BipedalWalker-v3", "cair", ("trust_filter:'soft_q'",)),
    Row("bw", "cair-seeable-consistency", "cair_handover", "BipedalWalker-v3", "cair", ("consistency_prior:100",)),
    # Env kept near the buffer's actions (TD3+BC's term; 0.4 is TD3+BC's alpha 2.5, as teach_bc_coef's, fixed before
    # any run): against the divergence of Env's critic that RESULTS.md section 17 measured at the long budget
    Row("rpmb", "cair-push-envbc", "cair_handover", "RobotPushMultiReach-v0", "cair", ("env_bc_coef:0.4",)),
    Row("bw", "cair-seeable-envbc", "cair_handover", "BipedalWalker-v3", "cair", ("env_bc_coef:0.4",)),
    # both learners kept near the actions the blend took (Teach's term on all of its buffer's actions instead of the
    # approved ones, at the shipped 0.4): section 17 found Teach's critic, too, rating its own actor's actions above
    # what they earn whenever success collapsed at the long budget
    Row("rpmb", "cair-push-bcboth", "cair_handover", "RobotPushMultiReach-v0", "cair",
        ("env_bc_coef:0.4", "teach_bc_actions:'taken'")),
    # Teach's horizon shortened (teach_gamma 0.9 instead of the reference code's 0.99, fixed before any run): a
    # teacher's +1/-1 judges the step it follows, and a shorter horizon bounds what Teach's critic can over-rate
    # (+-10 instead of +-100) and how far its bootstrap compounds it
    Row("rpmb", "cair-push-tgamma09", "cair", "RobotPushMultiReach-v0", "cair", ("teach_gamma:0.9",)),
    # Teach's critic kept from over-rating its own actor's actions (CQL's conservative term against the blend's
    # actions, weight 1: the scale of one step's feedback, fixed before any run), the remedy aimed at what section
    # 17 found at every collapse, without pulling Teach's actor to the blend's actions as bcboth did
    Row("rpmb", "cair-push-cql1", "cair_handover", "RobotPushMultiReach-v0", "cair", ("teach_cql_coef:1.0",)),
    # both learners' pathologies at once, each with the setting that fixed it alone (section 17: teach_gamma 0.9 kept
    # Teach's critic in range while Env's diverged; env_bc_coef 0.4 kept Env's while Teach's collapsed)
    Row("rpmb", "cair-push-tgamma09-envbc", "cair_handover", "RobotPushMultiReach-v0", "cair",
        ("teach_gamma:0.9", "env_bc_coef:0.4")),
    # the same two values on BipedalWalker-v3, where Env's critic diverged too (section 17: +5,782 at 100,000 steps)
    # and where the paper says CAIR is overtaken: one setting for both tasks, nothing tuned for this one
    Row("bw", "cair-seeable-tgamma09-envbc", "cair_handover", "BipedalWalker-v3", "cair",
        ("teach_gamma:0.9", "env_bc_coef:0.4")),
    # a teacher who stops (hyperparams/cair_stops.yml: silent after 10,000 signals on reading B, 30,000 on
    # BipedalWalker-v3), with the paper's blend and with the trust following the teacher's engagement
    Row("rpmb", "cair-push-stops", "cair", "RobotPushMultiReach-v0", "cair_stops"),
    Row("rpmb", "cair-push-stops-engagement", "cair_handover", "RobotPushMultiReach-v0", "cair_stops",
        ("engagement_window:1000",)),
    Row("bw", "cair-seeable-stops", "cair", "BipedalWalker-v3", "cair_stops"),
    Row("bw", "cair-seeable-stops-engagement", "cair_handover", "BipedalWalker-v3", "cair_stops", ("engagement_window:2000",)),
]  # fmt: skip
# Env learning from the blend's data (issue 49), each mechanism alone on the shipped CAIR entry, then together: LayerNorm
# in both critics (RLPD), Teach's proposal in Env's TD target (IBRL), Env acting alone on a quarter of the training
# episodes (Jump-Start RL / tandem RL's "a share of its own actions"; 0.25 fixed before any run). Small networks
# (64x64, about a third of a 256x256 step's cost) for the exploratory ablation, SAC with the same networks beside.
SMALL = "dict(net_arch=[64, 64])"
SMALL_LN = "dict(net_arch=[64, 64], critic_layer_norm=True)"
ENV_LEARNING_MECHANISMS = {
    "ln": (f"policy_kwargs:{SMALL_LN}",),
    "ibrl": (f"policy_kwargs:{SMALL}", "teach_proposal_target:True"),
    "jsrl": (f"policy_kwargs:{SMALL}", "env_episode_share:0.25"),
    "all": (f"policy_kwargs:{SMALL_LN}", "teach_proposal_target:True", "env_episode_share:0.25"),
    # added after seed 0 of the single mechanisms (IBRL's target diverged there; LayerNorm and Env's episodes each
    # lifted Env alone): the two together, not in the profile's default rows
    "ln-jsrl": (f"policy_kwargs:{SMALL_LN}", "env_episode_share:0.25"),
}
ENV_LEARNING_ROWS = [
    Row("rpmb", "cair-push-small", "cair", "RobotPushMultiReach-v0", "cair", (f"policy_kwargs:{SMALL}",)),
    Row("rpmb", "sac-small", "sac", "RobotPushMultiReach-v0", "sac", (f"policy_kwargs:{SMALL}",)),
    *[Row("rpmb", f"cair-push-small-{name}", "cair", "RobotPushMultiReach-v0", "cair", params)
      for name, params in ENV_LEARNING_MECHANISMS.items()],
    # BipedalWalker-v3 with the shipped entry's networks (400x300: the walk is the signal there, and Env's critic left
    # its range by 35,000 steps on seed 6 at that size); the base row is rerun so that its evaluations read Env and
    # Teach alone. LayerNorm through the entry's policy_kwargs, kept otherwise.
    *[Row("bw", f"cair-seeable-{name}", "cair", "BipedalWalker-v3", "cair", params)
      for name, params in {
          "el": (),
          "ln": ("policy_kwargs:dict(net_arch=[400, 300], critic_layer_norm=True)",),
          "ibrl": ("teach_proposal_target:True",),
          "jsrl": ("env_episode_share:0.25",),
          # (added when LayerNorm with Env's episodes led on reading B's seeds 0 and 2)
          "ln-jsrl": ("policy_kwargs:dict(net_arch=[400, 300], critic_layer_norm=True)", "env_episode_share:0.25"),
      }.items()],
]  # fmt: skip


# The learnability ladder of reading B (issue 50): SAC (the same networks as the env-learning ablation's SAC) on a
# dense shaped reward, and on each paper teacher's signal as its reward (sb3_cair.envs.rewards), beside SAC on the
# task's reward (sac-small) and CAIR (the env-learning rows): is the task learnable by this SAC at this budget, and how
# much of it does each teacher's signal carry for a learner that chooses its own actions?
def _sac_with(*wrappers: str) -> tuple[str, ...]:
    return (f"policy_kwargs:{SMALL}", f"env_wrapper:{list(wrappers)!r}")


LADDER_ROWS = [
    Row("rpmb", "sac-small-dense", "sac", "RobotPushMultiReach-v0", "sac",
        _sac_with("sb3_cair.envs.rewards.DenseShapedReward")),
    *[Row("rpmb", f"sac-small-{name}-signal", "sac", "RobotPushMultiReach-v0", "sac",
          _sac_with(f"sb3_cair.teachers.{teacher}", "sb3_cair.envs.rewards.FeedbackAsReward"))
      for name, teacher in (("push", "PushTeacher"), ("pg", "PushGoalTeacher"), ("goalpush", "GoalPushTeacher"))],
]  # fmt: skip

# The observation, judged by the ladder (issue 50): without the ball's rotation and angular velocity
# (sb3_cair.envs.observations.WithoutBallRotation, after the teacher) and with observations normalized (VecNormalize,
# the zoo's normalize), each on SAC on the task's reward, SAC on the dense shaped reward and the env-learning
# ablation's CAIR push row: a variant that learns better on every rung becomes a new task id.
OBSERVATION_VARIANTS = {
    "norot": ("sb3_cair.envs.observations.WithoutBallRotation",),
    "norm": (),
}
OBSERVATION_ROWS = [
    *[Row("rpmb", f"{base}-{variant}", algo, "RobotPushMultiReach-v0", algo,
          (f"policy_kwargs:{SMALL}", f"env_wrapper:{[*teacher, *wrappers]!r}" if teacher or wrappers else "",
           *(("normalize:True",) if variant == "norm" else ())))
      for variant, wrappers in OBSERVATION_VARIANTS.items()
      for base, algo, teacher in (("sac-small", "sac", []),
                                  ("sac-small-dense", "sac", ["sb3_cair.envs.rewards.DenseShapedReward"]),
                                  ("cair-push-small", "cair", ["sb3_cair.teachers.PushTeacher"]))],
]  # fmt: skip
OBSERVATION_ROWS = [Row(r.task, r.name, r.algo, r.env_id, r.conf, tuple(p for p in r.params if p)) for r in OBSERVATION_ROWS]

STOPS = ("cair-push-stops", "cair-push-stops-engagement", "cair-seeable-stops", "cair-seeable-stops-engagement")

# The learner study's confirmation (seeds 3-5): the shipped CAIR rows and every baseline.
CONFIRM_ROWS = [
    *["bw/cair-seeable", "bw/sac", "bw/td3"],
    *["rpm/cair-pg", "rpm/sac", "rpm/td3", "rpm/sac-her", "rpm/sac-her-6envs", "rpm/cair-push"],
]


@dataclass(frozen=True)
class Budget:
    steps: int
    eval_freq: int
    eval_episodes: int
    checkpoint_every: int | None = None  # env steps between restart points (a multiple of eval_freq); None: none
    final_episodes: int = 0  # episodes of the final evaluation at the end (--final-eval-episodes); 0: none

    def __post_init__(self) -> None:
        if self.checkpoint_every is not None and self.checkpoint_every % self.eval_freq:
            raise ValueError(f"checkpoint_every ({self.checkpoint_every}) must be a multiple of eval_freq ({self.eval_freq})")


#: the hand-over setting each task's confirmation runs (``handover-confirm``), chosen on the tuning seeds by the rules
#: in RESULTS.md section 17; ``benchmarks/verdict.py`` judges the same rows
CONFIRM_CHOSEN = {"rpmb": "cair-push-tgamma09-envbc", "bw": "cair-seeable-envbc"}

PROFILES: dict[str, dict] = {
    # Seconds: two rows, one seed, a few hundred steps (no learning to speak of; it checks the pipeline).
    "smoke": {
        "seeds": [0],
        "rows": ["rpm/cair-push", "rpm/sac"],
        "budgets": {"rpm": Budget(400, 200, 2), "bw": Budget(400, 200, 1)},
        "params": ["learning_starts:100", "batch_size:64"],
    },
    # The whole matrix (the shipped CAIR rows, the paper's setting, the baselines) at 3 seeds: about three hours on
    # a 2-core machine.
    "quick": {
        "seeds": [0, 1, 2],
        "rows": [f"{r.task}/{r.name}" for r in ROWS + PAPER_ROWS],
        "budgets": {"rpm": Budget(20_000, 2_000, 10), "bw": Budget(30_000, 3_000, 5)},
        "params": [],
    },
    # The learner study's confirmation: the chosen CAIR settings against the baselines on seeds 3-5, which chose
    # nothing (the ablation used seeds 0-2). Quick budget; all rows timed in the same session, two cells at a
    # time, so that per-wall-clock comparisons hold. The CAIR rows are the ablation rows the study chose.
    "confirm": {
        "seeds": [3, 4, 5],
        "rows": CONFIRM_ROWS,
        "budgets": {"rpm": Budget(20_000, 2_000, 10), "bw": Budget(30_000, 3_000, 5)},
        "params": [],
    },
    # CAIR with imperfect teachers against SAC (NOISE_ROWS), in the quick profile's folder: its cair-seeable
    # (no noise) and sac cells of the same seeds are reused, not rerun.
    "noise": {
        "seeds": [0, 1, 2],
        "rows": ["bw/cair-seeable", "bw/sac", *[f"{r.task}/{r.name}" for r in NOISE_ROWS]],
        "budgets": {"bw": Budget(30_000, 3_000, 5)},
        "params": [],
        "folder": "quick",
    },
    # DQN-TAMER and Deep TAMER beside CAIR (push and P+G), in the quick profile's folder: its CAIR cells of the same
    # seeds are reused, not rerun.
    "tamer": {
        "seeds": [0, 1, 2],
        "rows": ["rpm/cair-push", "rpm/cair-pg", *[f"{r.task}/{r.name}" for r in TAMER_ROWS]],
        "budgets": {"rpm": Budget(20_000, 2_000, 10)},
        "params": [],
        "folder": "quick",
    },
    # Long enough to test the headline (Robot Push Multi at 50% success in about 25 minutes) and "CAIR is overtaken
    # later on BipedalWalker": 100,000 steps, the shipped CAIR rows and every baseline, 3 seeds. About 22 CPU-hours
    # (scaled from quick's cells: RPM CAIR ~85 min a cell, SAC ~45, BW CAIR ~55), so 11 h on two cores.
    "long": {
        "seeds": [0, 1, 2],
        "rows": [f"{r.task}/{r.name}" for r in ROWS],
        "budgets": {"rpm": Budget(100_000, 5_000, 20, 10_000), "bw": Budget(100_000, 5_000, 5, 10_000)},
        "params": [],
    },
    # Both readings of Robot Push Multi at the quick budget (20,000 steps): reading B's rows (task "rpmb") and the
    # goal-push teacher on reading A, in the quick profile's folder beside reading A's rows of the same seeds and
    # budget. Reading B's seeds first, so that a sitting cut short has whole seeds of it.
    "quick-reach": {
        "seeds": [0, 1, 2],
        "rows": [*[f"{r.task}/{r.name}" for r in READING_B_ROWS], f"rpm/{GOALPUSH_A_ROW.name}"],
        "budgets": {"rpmb": Budget(20_000, 2_000, 10), "rpm": Budget(20_000, 2_000, 10)},
        "params": [],
        "folder": "quick",
    },
    # DQN-TAMER and Deep TAMER on reading B, with and without the options, beside CAIR's reading-B cells of the same
    # seeds (quick-reach's, in the same folder, reused).
    "tamer-reach": {
        "seeds": [0, 1, 2],
        "rows": ["rpmb/cair-push", "rpmb/cair-pg", *[f"{r.task}/{r.name}" for r in READING_B_TAMER_ROWS]],
        "budgets": {"rpmb": Budget(20_000, 2_000, 10)},
        "params": [],
        "folder": "quick",
    },
    # The same at the long budget (100,000 steps, evaluation every 5,000 over 20 episodes), in the long profile's
    # folder beside reading A's rows.
    "long-reach": {
        "seeds": [0, 1, 2],
        "rows": [*[f"{r.task}/{r.name}" for r in READING_B_ROWS], f"rpm/{GOALPUSH_A_ROW.name}"],
        "budgets": {"rpmb": Budget(100_000, 5_000, 20, 10_000), "rpm": Budget(100_000, 5_000, 20, 10_000)},
        "params": [],
        "folder": "long",
    },
    # The hand-over's ablation on the tuning seeds (issue 24): reading B at the quick budget beside quick-reach's
    # CAIR push and SAC cells (reused), and BipedalWalker-v3 at 100,000 steps beside the long profile's (reused).
    "handover": {
        "seeds": [0, 1, 2],
        "rows": [
            "rpmb/cair-push",
            "rpmb/sac",
            *[f"{r.task}/{r.name}" for r in HANDOVER_ROWS if r.task == "rpmb" and r.name not in STOPS],
        ],
        "budgets": {"rpmb": Budget(20_000, 2_000, 10)},
        "params": [],
        "folder": "quick",
    },
    # A teacher who stops half-way through the quick budget on reading B, beside the same cells as "handover".
    "handover-stops": {
        "seeds": [0, 1, 2],
        "rows": ["rpmb/cair-push", "rpmb/sac", "rpmb/cair-push-stops", "rpmb/cair-push-stops-engagement"],
        "budgets": {"rpmb": Budget(20_000, 2_000, 10)},
        "params": [],
        "folder": "quick",
    },
    # The hand-over at the long budget on reading B, where Env's critic diverges (section 17), beside long-reach's
    # CAIR push and SAC cells (reused).
    "handover-long": {
        "seeds": [0, 1, 2],
        "rows": [
            "rpmb/cair-push",
            "rpmb/sac",
            "rpmb/cair-push-envbc",
            "rpmb/cair-push-bcboth",
            "rpmb/cair-push-tgamma09",
            "rpmb/cair-push-cql1",
            "rpmb/cair-push-tgamma09-envbc",
        ],
        "budgets": {"rpmb": Budget(100_000, 5_000, 20, 10_000)},
        "params": [],
        "folder": "long",
    },
    "handover-bw": {
        "seeds": [0, 1, 2],
        "rows": ["bw/cair-seeable", "bw/sac", *[f"{r.task}/{r.name}" for r in HANDOVER_ROWS if r.task == "bw"]],
        "budgets": {"bw": Budget(100_000, 5_000, 5, 10_000)},
        "params": [],
        "folder": "long",
    },
    # The hand-over's confirmation (issue 24) on seeds 6-8, which chose nothing: the settings chosen on the tuning seeds
    # by the rules in RESULTS.md section 17, per task, against the paper's blend (the shipped entry) and the baselines.
    # Reading B at the long budget: teach_gamma 0.9 with env_bc_coef 0.4, against SAC, TD3 and both HER rows.
    # BipedalWalker-v3 to 200,000 steps (twice the tuning budget; the paper's curves run 300 episodes, not a step
    # count, so where it says CAIR is overtaken is not known in steps): env_bc_coef 0.4 alone, which handover-bw's
    # seeds 0-2 showed not below the paper's blend at the last evaluation (teach_gamma 0.9 loses the walk), against
    # SAC and TD3. Every cell takes a checkpoint every 10,000 steps and goes on across sittings while the machine keeps
    # them. 200,000 steps, not the 300,000: a 300,000-step CAIR cell takes 3-4.5 hours here, longer than a
    # sitting, and a machine that does not keep its checkpoints between sittings (2026-12-18) loses such a cell every
    # time. At 200,000, measured on seed 6 beside one other job, the shipped CAIR took 181 minutes and env_bc_coef's
    # 207, so neither ends within a 3-hour sitting that way; alone with --threads 2 (1.38 times as fast, RESULTS.md
    # 18) about 2.2 and 2.5 hours (estimates). About 38 CPU-hours here (scaled from the long cells).
    "handover-confirm": {
        "seeds": [6, 7, 8],
        "rows": [
            f"rpmb/{CONFIRM_CHOSEN['rpmb']}",
            "rpmb/cair-push",
            *[f"rpmb/{name}" for name in ("sac", "td3", "sac-her", "sac-her-6envs")],
            f"bw/{CONFIRM_CHOSEN['bw']}",
            "bw/cair-seeable",
            "bw/sac",
            "bw/td3",
        ],
        "budgets": {"rpmb": Budget(100_000, 5_000, 20, 10_000), "bw": Budget(200_000, 5_000, 5, 10_000)},
        "params": [],
    },
    # Env learning from the blend's data (issue 49): the ablation on the tuning seeds, reading B at 50,000 steps (Env's
    # critic leaves its range from about 35,000 steps at the long budget, RESULTS.md 17), small networks, every CAIR
    # evaluation reading the blend, Env alone and Teach alone. Checkpoints every 10,000 steps (resumable on the same
    # machine). About 13 min a CAIR cell, 7 a SAC cell, two 1-thread cells side by side here.
    "env-learning": {
        "seeds": [0, 1, 2],
        "rows": [
            f"{r.task}/{r.name}" for r in ENV_LEARNING_ROWS if r.task == "rpmb" and not r.name.endswith(("-all", "-ln-jsrl"))
        ],
        "budgets": {"rpmb": Budget(50_000, 2_500, 10, 10_000)},
        "params": [],
        "folder": "env_learning",
    },
    # The same ablation at 100,000 steps (issue 49 item 3's second budget), for the rows that kept Env's critic in
    # range at 50,000 (LayerNorm, Env's episodes, both) beside the shipped row and SAC; evaluations as the long
    # profile's (every 5,000 over 20: random_floor.py's "long" resets), a final evaluation of 100 episodes. Not run
    # yet: about 60-70 min a CAIR cell and 26 a SAC cell here, two at a time; checkpoints every 10,000 steps (a cell
    # resumes on the same machine).
    "env-learning-100k": {
        "seeds": [0, 1, 2],
        "rows": [
            f"rpmb/{name}"
            for name in (
                "cair-push-small",
                "sac-small",
                "cair-push-small-ln",
                "cair-push-small-jsrl",
                "cair-push-small-ln-jsrl",
            )
        ],
        "budgets": {"rpmb": Budget(100_000, 5_000, 20, 10_000, final_episodes=100)},
        "params": [],
        "folder": "env_learning_100k",
    },
    # The learnability ladder (issue 50) at the env-learning ablation's budget, in its folder beside sac-small and the
    # CAIR rows. Not run yet: about 12 min a cell here, two at a time.
    "ladder": {
        "seeds": [0, 1, 2],
        "rows": [f"{r.task}/{r.name}" for r in LADDER_ROWS],
        "budgets": {"rpmb": Budget(50_000, 2_500, 10, 10_000)},
        "params": [],
        "folder": "env_learning",
    },
    # The observation variants on three rungs of the ladder (issue 50), at its budget and in its folder, each cell
    # ending with a final evaluation of 100 episodes. Not run yet: about 13 min a SAC cell and 30 a CAIR cell here,
    # two at a time.
    "ladder-observation": {
        "seeds": [0, 1, 2],
        "rows": [f"{r.task}/{r.name}" for r in OBSERVATION_ROWS],
        "budgets": {"rpmb": Budget(50_000, 2_500, 10, 10_000, final_episodes=100)},
        "params": [],
        "folder": "env_learning",
    },
    # The same on BipedalWalker-v3 at 50,000 steps (CAIR walks by 40,000 on every tuning seed): the shipped entry
    # ("el": rerun with the per-learner evaluations), each mechanism alone, and the zoo's SAC; into the same folder.
    # Not run yet: about 25 min a CAIR cell here (estimate).
    "env-learning-bw": {
        "seeds": [0, 1, 2],
        "rows": ["bw/sac", *[f"bw/cair-seeable-{name}" for name in ("el", "ln", "jsrl", "ln-jsrl", "ibrl")]],
        "budgets": {"bw": Budget(50_000, 2_500, 5, 10_000)},
        "params": [],
        "folder": "env_learning",
    },
    # Paper-scale: 10 seeds, the zoo's budgets (for a bigger machine or a GPU).
    "paper": {
        "seeds": [0, 1, 2, 3, 4, 5, 9, 10, 11, 12],  # ten, without the confirmation's reserved 6-8
        "rows": [f"{r.task}/{r.name}" for r in ROWS],
        "budgets": {"rpm": Budget(200_000, 5_000, 20, 20_000), "bw": Budget(500_000, 10_000, 10, 20_000)},
        "params": [],
    },
}


#: seeds kept for one profile's confirmation (they choose nothing): run.py refuses them in any other profile
RESERVED_SEEDS = {
    6: "handover-confirm", 7: "handover-confirm", 8: "handover-confirm",
    # issue 49's confirmation of the setting the env-learning ablation chooses (its profile is added with the choice)
    13: "env-learning-confirm", 14: "env-learning-confirm", 15: "env-learning-confirm",
}  # fmt: skip

#: every row any profile may name, by "task/name"
KNOWN_ROWS = {
    f"{r.task}/{r.name}": r
    for r in [*ROWS, *PAPER_ROWS, *ABLATION_ROWS, *NOISE_ROWS, *TAMER_ROWS, *READING_B_ROWS, *READING_B_TAMER_ROWS,
              *HANDOVER_ROWS, *ENV_LEARNING_ROWS, *LADDER_ROWS, *OBSERVATION_ROWS, GOALPUSH_A_ROW]
}  # fmt: skip
