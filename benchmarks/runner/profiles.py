"""
The benchmark matrix's budgets (steps and the evaluation schedule) and profiles (which rows, seeds and budgets run
together, into which results folder), as data; the rows are :mod:`runner.rows`'s (re-exported here).
"""

from __future__ import annotations

from dataclasses import dataclass

from .rows import (  # noqa: F401  (re-exported: the profiles' users import rows from here)
    ABLATION_ROWS,
    CAPACITY_NETS,
    CAPACITY_ROWS,
    CAPACITY_TRIALS,
    CONFIRM_ROWS,
    ENV_LEARNING_MECHANISMS,
    ENV_LEARNING_ROWS,
    GOALPUSH_A_ROW,
    HANDOVER_ROWS,
    KNOWN_ROWS,
    LADDER_ROWS,
    NOISE_ROWS,
    NORMALIZE_OBS,
    OBSERVATION_ROWS,
    OBSERVATION_VARIANTS,
    PAPER_ROWS,
    READING_B_ROWS,
    READING_B_TAMER_ROWS,
    ROWS,
    SMALL,
    SMALL_LN,
    STOPS,
    TAMER_OPTIONS,
    TAMER_ROWS,
    Row,
)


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
#: the setting issue 49's confirmation (``env-learning-confirm``) runs, per task, chosen on seeds 0-2 by the rule in
#: docs/results/env_learning.md: LayerNorm in both learners' critics with Env acting a quarter of the episodes alone
#: (the outcome hand-over on top of it lost on reading B: mean over the run 0.47 against 0.50, seed 0's final 0.34
#: against 0.94)
ENV_CONFIRM_CHOSEN = {"rpmb": "cair-push-small-ln-jsrl", "bw": "cair-seeable-ln-jsrl"}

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
            f"{r.task}/{r.name}"
            for r in ENV_LEARNING_ROWS
            if r.task == "rpmb" and not r.name.endswith(("-all", "-ln-jsrl", "-softq", "-outcome"))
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
                "cair-push-small-ln-jsrl-softq",
                "cair-push-small-ln-jsrl-outcome",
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
    # Capacity at equal budget (issue 50 item 4; rows.CAPACITY_ROWS): 12 trials each for SAC and CAIR on reading B at
    # the quick budget, seeds 0-1, a final evaluation of 100 episodes. Not run yet: 48 cells, the [512, 512, 512] and
    # batch-2048 ones many times a 64x64 cell's cost; for Ray (--backend ray) or a bigger machine.
    "capacity": {
        "seeds": [0, 1],
        "rows": [f"{r.task}/{r.name}" for r in CAPACITY_ROWS],
        "budgets": {"rpmb": Budget(20_000, 2_000, 10, final_episodes=100)},
        "params": [],
        "folder": "capacity",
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
    # BipedalWalker-v3 at 100,000 steps (the long profile's budget and schedule; its bw/sac and bw/cair-seeable cells
    # of seeds 0-2 are the baselines on the same resets): LayerNorm with Env's episodes, with and without the outcome
    # hand-over, which needs Env's episodes to act (about 20 of them in 50,000 steps). Not run: the outcome hand-over
    # lost on reading B first (docs/results/tried.md). About 100 min a cell here, two at a time (estimate).
    "env-learning-bw-100k": {
        "seeds": [0, 1, 2],
        "rows": ["bw/cair-seeable-ln-jsrl", "bw/cair-seeable-ln-jsrl-outcome"],
        "budgets": {"bw": Budget(100_000, 5_000, 5, 10_000)},
        "params": [],
        "folder": "env_learning_100k",
    },
    # Issue 49's confirmation on seeds 13-15, which chose nothing: the setting chosen on seeds 0-2 (ENV_CONFIRM_CHOSEN)
    # against the paper's blend (the shipped entry as the ablation ran it: conf cair, 256x256 networks on reading B)
    # and the baselines, at the handover-confirm profile's budgets: reading B at 100,000 steps with a final evaluation
    # of 100 episodes, against SAC with the zoo's networks and with the ablation's 64x64 (sac-small), TD3 and both HER
    # rows; BipedalWalker-v3 at 200,000 steps against SAC and TD3 (the zoo's tuned entries). Every cell takes a
    # checkpoint every 10,000 steps and goes on across sittings while the machine keeps them.
    "env-learning-confirm": {
        "seeds": [13, 14, 15],
        "rows": [
            *[f"{task}/{name}" for task, name in ENV_CONFIRM_CHOSEN.items()],
            *[f"rpmb/{name}" for name in ("cair-push", "sac", "sac-small", "td3", "sac-her", "sac-her-6envs")],
            *[f"bw/{name}" for name in ("cair-seeable", "sac", "td3")],
        ],
        "budgets": {
            "rpmb": Budget(100_000, 5_000, 20, 10_000, final_episodes=100),
            "bw": Budget(200_000, 5_000, 5, 10_000),
        },
        "params": [],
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
