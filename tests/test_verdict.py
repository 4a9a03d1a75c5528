"""A confirmation's bars (benchmarks/verdict.py) on made-up runs whose verdicts are known."""

import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import verdict  # noqa: E402
from runs import Run  # noqa: E402

STEPS = np.arange(1, 21) * 5000


def run(task, row, seed, values, seconds_per_step=0.02, load=None, threads=1, processors=()):
    values = np.asarray(values, dtype=float)
    wall = STEPS * seconds_per_step
    return Run(task, row, seed, STEPS, values, values, wall, float(wall[-1]), ["python"], "c", "t", 100_000, load=load,
               threads=threads, processors=processors)  # fmt: skip


def flat(level):
    return [level] * len(STEPS)


def rows_of(runs):
    rows = {}
    for r in runs:
        rows.setdefault(r.row, []).append(r)
    return rows


def bars(lines, name):
    """The bar lines under a row's heading."""
    start = lines.index(next(line for line in lines if line.startswith(f"**{name}**")))
    end = lines.index("", start)
    return lines[start + 1 : end]


def test_robot_push_multi_bars_are_met_only_when_every_seed_reaches_half_and_the_mean_doubles_the_best_baseline():
    peak = [0.4] * 10 + [0.6, 0.5, 0.5] + [0.4] * 7  # 0.53 over 55,000-65,000 steps, mean 0.42
    runs = [run("rpmb", "cair-push-tgamma09-envbc", s, peak, 0.05) for s in (6, 7, 8)]
    runs += [run("rpmb", "cair-push", s, flat(0.25), 0.05) for s in (6, 7, 8)]
    runs += [run("rpmb", "sac", s, flat(0.15), 0.02) for s in (6, 7, 8)]
    runs += [run("rpmb", "td3", s, flat(0.1)) for s in (6, 7)]  # seed 8 not finished
    lines = verdict.rpm_lines("rpmb", rows_of(runs), "cair-push-tgamma09-envbc", "cair-push", None, None)
    assert "Seeds judged: [6, 7] (finished by cair-push-tgamma09-envbc, cair-push, sac, td3)." in lines
    assert any("cair-push-tgamma09-envbc/seed_8" in line and "left out" in line for line in lines)
    chosen = bars(lines, "cair-push-tgamma09-envbc")
    assert "**met** (on 2 of 2 seeds: 6, 7)" in chosen[0]
    assert "**met** (0.42 against sac's 0.15: 2.80x)" in chosen[1]
    # By SAC's end (100,000 steps at 0.02 s: 33.3 min), CAIR at 0.05 s a step has made 8 evaluations (40,000 steps):
    # none of the three yet, so per wall-clock bar 1 is missed, while its mean by then is still above twice SAC's.
    assert "by 33.3 min: bar 1 **missed** (on 0 of 2 seeds); bar 2 **met** (0.40 against sac's 0.15: 2.67x)" in chosen[2]
    paper = bars(lines, "cair-push")
    assert "**missed** (on 0 of 2 seeds)" in paper[0] and "**missed** (0.25 against sac's 0.15: 1.67x)" in paper[1]
    # one lucky evaluation at 0.6 among 0.4s is not 50%: the mean of three in a row is what the bar reads
    lucky = [run("rpmb", "cair-push-tgamma09-envbc", s, [0.4] * 10 + [0.6] + [0.4] * 9, 0.05) for s in (6, 7)]
    lines = verdict.rpm_lines("rpmb", rows_of([*lucky, *runs[6:8]]), "cair-push-tgamma09-envbc", "cair-push", None, None)
    assert "**missed** (on 0 of 2 seeds)" in bars(lines, "cair-push-tgamma09-envbc")[0]


def test_one_seed_that_never_reaches_half_misses_bar_one_and_a_missing_row_is_not_judged():
    runs = [run("rpmb", "cair-push-tgamma09-envbc", 6, [0.6] + [0.5] * 19)]
    runs += [run("rpmb", "cair-push-tgamma09-envbc", 7, flat(0.45))]
    runs += [run("rpmb", "sac", s, flat(0.1)) for s in (6, 7)]
    lines = verdict.rpm_lines("rpmb", rows_of(runs), "cair-push-tgamma09-envbc", "cair-push", None, 10.0)
    chosen = bars(lines, "cair-push-tgamma09-envbc")
    assert "**missed** (on 1 of 2 seeds: 6)" in chosen[0] and "by 10.0 min" in chosen[2]
    assert not any(line.startswith("**cair-push**") for line in lines)  # no paper row finished: none judged
    none = verdict.rpm_lines("rpmb", rows_of(runs[2:]), "cair-push-tgamma09-envbc", "cair-push", None, None)
    assert "not judged (no finished cell of cair-push-tgamma09-envbc)" in none[-2]


def test_bipedalwalker_bars_read_every_evaluation_from_20000_steps_and_each_seed_at_the_last():
    rise = np.linspace(-100, 250, len(STEPS))
    runs = [run("bw", "cair-seeable-tgamma09-envbc", 6, rise + 60), run("bw", "cair-seeable-tgamma09-envbc", 7, rise - 10)]
    runs += [run("bw", "cair-seeable", s, np.minimum(rise + 80, 150)) for s in (6, 7)]  # flattens: overtaken
    runs += [run("bw", "sac", s, rise, 0.01) for s in (6, 7)]
    runs += [run("bw", "td3", s, rise - 50, 0.01) for s in (6, 7)]
    lines = verdict.bw_lines(rows_of(runs), "cair-seeable-tgamma09-envbc", "cair-seeable", None)
    chosen = bars(lines, "cair-seeable-tgamma09-envbc")
    assert "**met** (17 evaluations)" in chosen[0]  # seed mean rise + 25 beats SAC's rise everywhere
    assert "**missed** (seed 6: 310.0 against 250.0, seed 7: 240.0 against 250.0)" in chosen[1]
    # Per wall-clock SAC runs twice as fast per step, so by its end CAIR is behind it.
    assert "bar 3 **missed**" in chosen[2]
    paper = bars(lines, "cair-seeable")
    assert "Bar 3" in paper[0] and "**missed** (not above at" in paper[0]
    crossover = next(line for line in lines if line.startswith("The crossover"))
    assert "70,000" not in crossover and "85,000" in crossover and crossover.endswith("100,000.")
    missing = verdict.bw_lines(rows_of(runs[:6]), "cair-seeable-tgamma09-envbc", "cair-seeable", None)
    assert "not judged (no finished cell of td3)" in missing[-2]


def test_cells_on_other_threads_or_processors_are_called_out_beside_the_wall_clock_bars():
    from runs import processors_of, threads_of

    assert threads_of(["python", "-m", "sb3_cair.train", "--num-threads", "2", "--seed", "7"]) == 2
    assert threads_of(["python", "-m", "sb3_cair.train"]) == 1
    record = {"cpu": "B", "sittings": [{"cpu": "A"}, {"cpu": None}, {"cpu": "B"}]}
    assert processors_of(record) == ("A", "B") and processors_of({"status": "done"}) == ()
    alike = {name: [run("bw", name, 6, flat(0), processors=("A",))] for name in ("sac", "td3")}
    assert verdict.load_line(alike) == ["Mean load average during the cells, per row: sac not recorded; td3 not recorded.", ""]
    mixed = {"sac": alike["sac"], "cair": [run("bw", "cair", 6, flat(0), threads=2, processors=("A", "B"))]}
    lines = verdict.load_line(mixed)
    assert "different torch threads** (per row, by seed: sac 1; cair 2)" in lines[1]
    assert "different or unrecorded processors** (per row, by seed: sac A; cair A, B;" in lines[2]
    unrecorded = {"sac": alike["sac"], "td3": [run("bw", "td3", 6, flat(0))]}
    assert "td3 not recorded" in verdict.load_line(unrecorded)[1]


def test_the_script_writes_a_verdict_for_a_folder_and_refuses_what_is_not_one(tmp_path, capsys):
    assert verdict.main([str(tmp_path)]) == 0
    assert "nothing judged" in (tmp_path / "verdict.md").read_text()
    with pytest.raises(SystemExit):
        verdict.main([str(tmp_path / "verdict.md")])
    assert "is not a folder" in capsys.readouterr().err
    with pytest.raises(SystemExit, match="task/name"):
        verdict.main([str(tmp_path), "--chosen", "cair-push"])


def test_env_bars_flag_a_critic_out_of_range_and_read_env_alone_against_the_best_sac_at_100000_steps():
    def cair(seed, q_high, env_level):
        r = run("rpmb", "cair-push-small-ln-jsrl", seed, flat(0.5))
        r.readings = {"q_mean": np.linspace(-60, q_high, len(STEPS)), "ent_coef": np.full(len(STEPS), 0.05)}
        r.alone = {"env": np.array([0.1] * 17 + [env_level] * 3)}  # the three evaluations up to 100,000 steps
        return r

    def sac(row, seed, level):
        r = run("rpmb", row, seed, flat(level))
        r.readings = {"q_mean": np.full(len(STEPS), -50.0), "ent_coef": np.full(len(STEPS), 0.04)}
        return r

    baselines = [sac("sac", s, 0.2) for s in (13, 14)] + [sac("sac-small", s, 0.3) for s in (13, 14)]
    good = [cair(13, -20, 0.4), cair(14, -10, 0.3)]
    lines = verdict.env_lines("rpmb", rows_of([*good, *baselines]), "cair-push-small-ln-jsrl", "cair-push", None)
    chosen = bars(lines, "cair-push-small-ln-jsrl")
    assert "**met** (seeds 13, 14)" in chosen[0]
    assert "**met** (0.35 against sac-small's 0.30; seed 13: 0.40, seed 14: 0.30)" in chosen[1]  # the better SAC row
    bad = [cair(13, 40, 0.1), cair(14, -10, 0.3)]  # seed 13's critic reaches +40, where nothing above 0 exists
    chosen = bars(verdict.env_lines("rpmb", rows_of([*bad, *baselines]), "cair-push-small-ln-jsrl", "cair-push", None),
                  "cair-push-small-ln-jsrl")  # fmt: skip
    assert "**missed** (seed 13: Env critic -60 to +40)" in chosen[0]
    assert "**missed** (0.20 against sac-small's 0.30" in chosen[1]
    none = verdict.env_lines("rpmb", rows_of(good), "cair-push-small-ln-jsrl", "cair-push", None)
    assert "not judged (no finished cell of every baseline)" in none[-2]


def test_the_random_floor_is_read_on_the_rows_own_seeds_or_said_to_be_missing(tmp_path, monkeypatch):
    import json

    import runs

    floors = {"long, reading B": {"success_rate": 0.5, "episodes": 1200},  # seeds 0-2's: not these rows' resets
              "long, reading B, seeds 13 14 15": {"success_rate": 0.11, "episodes": 1200}}  # fmt: skip
    (tmp_path / "random_floor.json").write_text(json.dumps({"floors": floors}))
    monkeypatch.setattr(runs, "FLOOR", tmp_path / "random_floor.json")
    confirm = rows_of([run("rpmb", "sac", seed, flat(0.2)) for seed in (13, 14, 15)])
    line = " ".join(verdict.floor_lines("rpmb", confirm))
    assert "seeds 13, 14, 15): 0.11 [0.09, 0.13] over 1,200 episodes" in line
    other = rows_of([run("rpmb", "sac", seed, flat(0.2)) for seed in (6, 7, 8)])
    line = " ".join(verdict.floor_lines("rpmb", other))
    assert "not measured" in line and "random_floor.py --seeds 6 7 8" in line and "0.5" not in line
