"""Write the tutorial notebooks (nbformat v4, no outputs) from the cells below.

    python notebooks/make_notebooks.py          # rewrites notebooks/*.ipynb

Edit the cells here, not the .ipynb files, so the notebooks stay reviewable and output-free.
Each notebook runs against the public API with a tiny budget (tests/test_notebooks.py executes
them); raise the budgets at the top of each notebook to get policies that actually pour.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

HERE = Path(__file__).resolve().parent

QUICKSTART = [
    (
        "md",
        """# 01 Quickstart: the pouring task, a scripted pour, one PPO policy

A Franka Panda holds a glass of particle "liquid" over a container on a scale. This notebook
builds the task, runs a scripted reference pour, trains one policy with PPO under the paper's
reward `R = exp(-t / w_t) * w_a * A - w_e * E` for a tiny budget, and looks at its episode: the
scale force, the end-effector trajectory and a storyboard. Every episode is an
`EpisodeRecord`, the one data record that features, labels, figures and recordings read.""",
    ),
    (
        "code",
        """%matplotlib inline
import matplotlib.pyplot as plt
import numpy as np

from evorew.pour import evaluate, render, zoo
from evorew.pour.batch import BatchEnv
from evorew.pour.config import TaskConfig
from evorew.ppo import PPOConfig, train_population
from evorew.reward import RewardWeights

# Budget: tiny, so that the notebook runs in a minute or two on a laptop CPU. A policy
# needs about 1.2 x 10^6 env steps to learn the controlled pour from upright
# (benchmarks/baseline_pour.py, BENCHMARKS.md); the shipped one is loaded below.
TOTAL_ENV_STEPS = 1024
ENVS = 8
ROLLOUT_STEPS = 64

task = TaskConfig()  # glass upright, the stream liquid, glass-pose actions at 25 Hz
env = BatchEnv(2, seed=0, config=task)
print(
    f"{env.num_envs} simulations, obs_dim {env.obs_dim}, act_dim {env.act_dim}, "
    f"control dt {env.control_dt} s, {task.episode_steps} steps per episode"
)""",
    ),
    ("md", "## A scripted pour from the skill zoo (the ground truth of the labelling)"),
    (
        "code",
        """params = zoo.variants("base_pour", 1, seed=0)[0]
scripted = zoo.run_script("base_pour", params, seed=0)
print("params", {k: round(v, 3) for k, v in params.items()})
print("final fractions", {k: round(v, 2) for k, v in scripted.final_fractions.items()})""",
    ),
    ("md", "## Train one policy with PPO (tiny budget)"),
    (
        "code",
        """weights = RewardWeights()  # the baseline w_a, w_t, w_e (w_t = 10 s: see RewardWeights)
ppo = PPOConfig(envs_per_member=ENVS, rollout_steps=ROLLOUT_STEPS, total_env_steps=TOTAL_ENV_STEPS)
result = train_population(
    lambda n, seed: BatchEnv(n, seed, task),
    np.array([[weights.w_a, weights.w_t, weights.w_e]]),
    seeds=[0],
    config=ppo,
    progress=False,
)
result.metrics[["update", "env_steps", "return", "poured_fraction", "steps_per_s"]]""",
    ),
    ("md", "## The shipped baseline: the controlled pour PPO learnt from upright"),
    (
        "code",
        """from evorew.behaviour.rubric import checks
from evorew.ppo.checkpoint import Checkpoint
from evorew.resources import asset

shipped = asset("baseline_pour.npz")  # found through the package, from any directory
baseline = evaluate.evaluate(
    Checkpoint.load(shipped).policy(), n_episodes=1, seed=123, config=task, source="baseline"
)[0]
print({k: v for k, v in checks(baseline).items() if not isinstance(v, float) or v == v})""",
    ),
    ("md", "## Its evaluation episode: scale force and end-effector trajectory"),
    (
        "code",
        """policy = result.checkpoints[0].policy(deterministic=True)
episode = evaluate.evaluate(policy, n_episodes=1, seed=123, config=task, source="policy:nb")[0]

fig, axes = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
for rec, name in (
    (scripted, "scripted base pour"),
    (baseline, "shipped baseline"),
    (episode, "PPO, tiny budget"),
):
    axes[0].plot(rec.time, rec.scale_force, label=name)
    axes[1].plot(rec.time, rec.ee_pos[:, 1], label=f"{name} (y)")
axes[0].axhline(episode.target_mass * 9.81, ls="--", color="k", label="target")
axes[0].set_ylabel("scale force [N]")
axes[1].set_ylabel("glass offset [m]")
axes[1].set_xlabel("time [s]")
for ax in axes:
    ax.legend(fontsize=8)""",
    ),
    (
        "code",
        """from evorew.record.figures import skill_figure

board = render.storyboard(scripted)  # initial, middle and final frame, re-posed from the record
skill_figure(scripted, "scripted base pour", board)""",
    ),
]

GRID = [
    (
        "md",
        """# 02 The paper's grid: mutate w_t and w_e, train, label, map weights to skills

The paper mutates the time weight w_t and the effort weight w_e on a Gaussian 5 x 5 grid,
trains PPO under each configuration and labels the resulting policies. evorew spreads w_t on a
log scale (`SearchConfig.t_scale = "log"`: 1-100 s around a 10 s baseline, where this task's
optimum moves; `"additive"` is the paper's literal form). Here: a 2 x 2 grid with
a tiny budget (`evorew.search.loop.run_grid`), automatic labels
(`evorew.pipeline.label_run`) and the weight -> skill map (`evorew.record.figures`).
`paper_repro/run.py --profile paper` runs the full experiment.""",
    ),
    (
        "code",
        """%matplotlib inline
import tempfile
from pathlib import Path

from evorew.config import load_config
from evorew.search.config import SearchConfig

# Tiny budget; the paper: grid_z = [-2, -1, 0, 1, 2], 3 seeds, 10 episodes, 10^6 steps.
OVERRIDES = [
    "grid_z=[-1.0, 1.0]",
    "seeds=[0]",
    "population=4",
    "eval_episodes=2",
    "ppo.envs_per_member=4",
    "ppo.rollout_steps=64",
    "ppo.total_env_steps=512",
]
config = load_config(SearchConfig, None, OVERRIDES)
run_dir = Path(tempfile.mkdtemp(prefix="evorew-grid-")) / "run"
print(config.baseline, config.t_scale, "sigma_t", config.sigma_t, "sigma_e", config.sigma_e)""",
    ),
    (
        "code",
        """from evorew.search.loop import run_grid

store = run_grid(config, run_dir)
store.candidates()[["candidate", "w_t", "w_e", "status", "poured_mean", "spilled_mean"]]""",
    ),
    ("md", "## Label every policy from its evaluation episodes"),
    (
        "code",
        """from evorew.behaviour.labelling import summary
from evorew.pipeline import label_run

candidates, episodes, model = label_run(run_dir)
print(summary(candidates, episodes))
candidates[["candidate", "w_t", "w_e", "label", "label_class", "label_explanation"]]""",
    ),
    ("md", "## The weight -> skill map and the comparison with the paper"),
    (
        "code",
        """from evorew.record import figures
from evorew.record.report import paper_comparison

fig = figures.weight_skill_map_figure(candidates)
print(paper_comparison(candidates))
fig""",
    ),
]

EXPLORE = [
    (
        "md",
        """# 03 Open-ended exploration: mutation, inheritance, novelty selection

Beyond the paper's fixed grid, `evorew.search.loop.run_explore` evolves reward weights: each
generation mutates parents' (w_t, w_e) with Gaussian noise, a child fine-tunes its parent's
policy with probability `inherit_prob` (else trains from scratch), and parents are chosen by
the novelty of their behaviour (k-nearest-neighbour distance in behaviour-feature space).
Distinct skills enter an archive. Tiny budget here; raise the PPO budget and generations to
find real skills.""",
    ),
    (
        "code",
        """%matplotlib inline
import tempfile
from pathlib import Path

from evorew.config import load_config
from evorew.search.config import SearchConfig
from evorew.search.loop import run_explore

OVERRIDES = [
    "population=3",
    "budget.max_generations=2",
    "inherit_prob=1.0",
    "selection=novelty",
    "novelty_k=2",
    "eval_episodes=2",
    "ppo.envs_per_member=4",
    "ppo.rollout_steps=64",
    "ppo.total_env_steps=512",
]
config = load_config(SearchConfig, None, OVERRIDES)
run_dir = Path(tempfile.mkdtemp(prefix="evorew-explore-")) / "run"
store = run_explore(config, run_dir)
table = store.candidates()
columns = ["candidate", "generation", "parent", "w_t", "w_e", "train_env_steps", "novelty"]
table[[*columns, "archived", "status"]]""",
    ),
    ("md", "## Lineage: who inherited from whom"),
    (
        "code",
        """children = table[table["parent"] != ""]
for _, row in children.iterrows():
    parent = table.set_index("candidate").loc[row["parent"]]
    print(
        f"{row['parent']} (w_t {parent['w_t']:.2f}, w_e {parent['w_e']:.2f}) -> "
        f"{row['candidate']} (w_t {row['w_t']:.2f}, w_e {row['w_e']:.2f}), "
        f"fine-tuned: {bool(row['init'])}"
    )""",
    ),
    ("md", "## What it found: labels and the skill archive"),
    (
        "code",
        """from evorew.behaviour.labelling import summary
from evorew.pipeline import label_run
from evorew.record import figures

candidates, episodes, _ = label_run(run_dir)
print(summary(candidates, episodes))
archive = candidates[candidates["archived"]]
print(f"archive: {len(archive)} of {len(candidates)} candidates")
archive[["candidate", "generation", "novelty", "label", "label_class"]]""",
    ),
    ("code", "figures.weight_skill_map_figure(candidates)"),
]

NOTEBOOKS = {
    "01_quickstart.ipynb": QUICKSTART,
    "02_grid.ipynb": GRID,
    "03_exploration.ipynb": EXPLORE,
}


def build(cells: list[tuple[str, str]]) -> nbformat.NotebookNode:
    """A v4 notebook of (kind, source) cells, kind ``md`` or ``code``, without outputs."""
    # fixed cell ids, so that regenerating an unchanged notebook gives the same file
    made = [new_markdown_cell(s) if k == "md" else new_code_cell(s) for k, s in cells]
    for i, cell in enumerate(made):
        cell["id"] = f"cell-{i:02d}"
    nb = new_notebook(
        cells=made,
        metadata={
            "kernelspec": {"display_name": "Python 3", "language": "python", "name": "python3"},
            "language_info": {"name": "python"},
        },
    )
    nbformat.validate(nb)
    return nb


def write_all(directory: Path = HERE) -> list[Path]:
    """Write every notebook of :data:`NOTEBOOKS` into ``directory`` atomically."""
    out = []
    for name, cells in NOTEBOOKS.items():
        path = directory / name
        fd, tmp = tempfile.mkstemp(dir=directory, prefix=name, suffix=".tmp")
        with os.fdopen(fd, "w") as f:
            nbformat.write(build(cells), f)
        os.replace(tmp, path)
        out.append(path)
    return out


if __name__ == "__main__":
    for p in write_all():
        print(f"wrote {p}")
