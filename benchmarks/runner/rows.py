"""
The benchmark matrix's rows as data: each an algorithm (and teacher) on a task, as a zoo command, grouped by the study
that added them. :mod:`runner.profiles` says which rows, seeds and budgets run together.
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
    # added after seed 1 of ln-jsrl at 100,000 steps (Env alone at 0.65-0.75 from 85,000 while Teach, and the blend
    # that trusts it, fell to 0.10-0.15; Env's critic in range): the blend's trust scaled by how surely Env's bounded
    # critic rates Teach's action below Env's own (HandoverCAIR's soft Q-filter; IBRL's acting rule, softened)
    "ln-jsrl-softq": (f"policy_kwargs:{SMALL_LN}", "env_episode_share:0.25", "trust_filter:'soft_q'"),
    # added after the soft Q-filter lost there (it handed over from the first evaluation, by a critic not yet right):
    # the trust handed over by what Env's own episodes achieve against the blend's (JSRL's curriculum reads the
    # learner's success), in blocks of 10 of Env's episodes (about 2,500 steps on reading B), fixed before any run
    "ln-jsrl-outcome": (f"policy_kwargs:{SMALL_LN}", "env_episode_share:0.25", "outcome_window:10"),
}
#: the mechanisms above that run as HandoverCAIR (--algo cair_handover): their options are not CAIR's
ENV_LEARNING_HANDOVER = ("ibrl", "all", "ln-jsrl-softq", "ln-jsrl-outcome")
ENV_LEARNING_ROWS = [
    Row("rpmb", "cair-push-small", "cair", "RobotPushMultiReach-v0", "cair", (f"policy_kwargs:{SMALL}",)),
    Row("rpmb", "sac-small", "sac", "RobotPushMultiReach-v0", "sac", (f"policy_kwargs:{SMALL}",)),
    # (IBRL's target lost: it is HandoverCAIR's, --algo cair_handover; the cells of seed 0 ran it as --algo cair)
    *[Row("rpmb", f"cair-push-small-{name}", "cair_handover" if name in ENV_LEARNING_HANDOVER else "cair",
          "RobotPushMultiReach-v0", "cair", params)
      for name, params in ENV_LEARNING_MECHANISMS.items()],
    # BipedalWalker-v3 with the shipped entry's networks (400x300: the walk is the signal there, and Env's critic left
    # its range by 35,000 steps on seed 6 at that size); the base row is rerun so that its evaluations read Env and
    # Teach alone. LayerNorm through the entry's policy_kwargs, kept otherwise.
    *[Row("bw", f"cair-seeable-{name}", "cair_handover" if name in ENV_LEARNING_HANDOVER else "cair", "BipedalWalker-v3",
          "cair", params)
      for name, params in {
          "el": (),
          "ln": ("policy_kwargs:dict(net_arch=[400, 300], critic_layer_norm=True)",),
          "ibrl": ("teach_proposal_target:True",),
          "jsrl": ("env_episode_share:0.25",),
          # (added when LayerNorm with Env's episodes led on reading B's seeds 0 and 2)
          "ln-jsrl": ("policy_kwargs:dict(net_arch=[400, 300], critic_layer_norm=True)", "env_episode_share:0.25"),
          # (added when the outcome hand-over held reading B's seed 1; at 50,000 steps Env acts about 20 episodes,
          # two blocks at most, so it runs at 100,000)
          "ln-jsrl-outcome": ("policy_kwargs:dict(net_arch=[400, 300], critic_layer_norm=True)",
                              "env_episode_share:0.25", "outcome_window:10"),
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

# Capacity at equal budget (issue 50 item 4): the same 12 trials for SAC and CAIR on reading B, from rl-zoo3's FetchPush
# entry (TQC+HER: batch 2048, [512, 512, 512], gamma 0.95) towards the shipped entries (batch 256, [256, 256], gamma
# 0.99) and the env-learning ablation's 64x64: network x batch x gamma, 3 x 2 x 2. SAC is the shipped sac.yml entry,
# CAIR the push entry with the env-learning ablation's leading mechanisms (LayerNorm in both critics, Env acting a
# quarter of the episodes); only the three settings change (gamma: Env's; Teach keeps its own). A setting is adopted
# only if it is better for both.
CAPACITY_NETS = {"64": "[64, 64]", "256": "[256, 256]", "512x3": "[512, 512, 512]"}
CAPACITY_TRIALS = [(net, batch, gamma) for net in CAPACITY_NETS for batch in (256, 2048) for gamma in (0.95, 0.99)]
CAPACITY_ROWS = [
    *[Row("rpmb", f"{base}-cap-{net}-b{batch}-g{gamma:g}", algo, "RobotPushMultiReach-v0", algo,
          (f"policy_kwargs:dict(net_arch={CAPACITY_NETS[net]}{extra})", f"batch_size:{batch}", f"gamma:{gamma}",
           *(("env_episode_share:0.25",) if algo == "cair" else ())))
      for net, batch, gamma in CAPACITY_TRIALS
      for base, algo, extra in (("sac", "sac", ""), ("cair-push-ln-jsrl", "cair", ", critic_layer_norm=True"))],
]  # fmt: skip

STOPS = ("cair-push-stops", "cair-push-stops-engagement", "cair-seeable-stops", "cair-seeable-stops-engagement")

# The learner study's confirmation (seeds 3-5): the shipped CAIR rows and every baseline.
CONFIRM_ROWS = [
    *["bw/cair-seeable", "bw/sac", "bw/td3"],
    *["rpm/cair-pg", "rpm/sac", "rpm/td3", "rpm/sac-her", "rpm/sac-her-6envs", "rpm/cair-push"],
]

# What the CAIR rows on the shipped entries (cair.yml and its teacher variants) ran before issue 49's setting shipped
# there: the rows above name the entry's settings they change, and every other one of these keys is pinned to the
# value the entry had when their cells ran, so that a committed cell's row keeps its meaning (and its command its
# result) when the entry changes.
_BLEND_ONLY = {"env_episode_share": "0.0"}  # the blend acts in every episode
PINNED_BEFORE_ISSUE_49 = {
    **{(conf, env_id): {"policy_kwargs": "dict(net_arch=[256, 256])", **_BLEND_ONLY}
       for conf in ("cair", "cair_pg", "cair_goalpush", "cair_noisy", "cair_sparse", "cair_oracle", "cair_stops")
       for env_id in ("RobotPushMulti-v0", "RobotPushMultiReach-v0")},
    **{(conf, "BipedalWalker-v3"): {"policy_kwargs": "dict(net_arch=[400, 300])", **_BLEND_ONLY}
       for conf in ("cair", "cair_stops")},
}  # fmt: skip


def pinned(row: Row) -> Row:
    """``row`` with the keys of :data:`PINNED_BEFORE_ISSUE_49` it does not set itself, where its entry is one of those."""
    pins = PINNED_BEFORE_ISSUE_49.get((row.conf or "", row.env_id)) if row.algo in ("cair", "cair_handover") else None
    if not pins:
        return row
    own = {param.split(":", 1)[0] for param in row.params}
    return Row(row.task, row.name, row.algo, row.env_id, row.conf,
               (*(f"{key}:{value}" for key, value in pins.items() if key not in own), *row.params))  # fmt: skip


#: every row any profile may name, by "task/name" (the CAIR rows on cair.yml's entries pinned: :func:`pinned`)
KNOWN_ROWS = {
    f"{r.task}/{r.name}": pinned(r)
    for r in [*ROWS, *PAPER_ROWS, *ABLATION_ROWS, *NOISE_ROWS, *TAMER_ROWS, *READING_B_ROWS, *READING_B_TAMER_ROWS,
              *HANDOVER_ROWS, *ENV_LEARNING_ROWS, *LADDER_ROWS, *OBSERVATION_ROWS, *CAPACITY_ROWS, GOALPUSH_A_ROW]
}  # fmt: skip
