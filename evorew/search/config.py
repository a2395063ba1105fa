"""The experiment config of a search run (grid or open-ended exploration), saved in run.json."""

from __future__ import annotations

import dataclasses
import math

from evorew.config import from_dict
from evorew.pour.config import TaskConfig
from evorew.ppo.config import POUR_BASELINE, PPOConfig
from evorew.reward import RewardWeights
from evorew.search.mutation import T_SCALES, Grid, make_grid

RULES = ("reflect", "clip")
#: ln(10) / 2: a log-scale sigma_t whose grid z = -2..2 spans a decade either side of the baseline.
LOG_DECADE_HALF = math.log(10.0) / 2
SELECTIONS = ("novelty", "uniform", "elitist")
EXECUTORS = ("local", "ray")
BACKENDS = ("ppo", "fake")


@dataclasses.dataclass(frozen=True)
class BudgetConfig:
    """When a run stops. A limit of 0 means no limit; the first limit reached stops the run
    cleanly between chunks (finished candidates are kept, the rest stay pending)."""

    max_trainings: int = 0
    """Most candidates trained (finished or failed) over the whole run, resumes included."""
    max_env_steps: int = 0
    """Most training env steps summed over finished candidates (all members' steps)."""
    max_wall_s: float = 0.0
    """Most wall-clock seconds of one invocation (``run_*`` or ``resume``), checked per chunk."""
    max_generations: int = 5
    """Explore mode: number of generations (including generation 0). Ignored by the grid."""

    def __post_init__(self) -> None:
        for name in ("max_trainings", "max_env_steps", "max_wall_s", "max_generations"):
            if getattr(self, name) < 0:
                raise ValueError(f"BudgetConfig.{name} must be >= 0 (0 = no limit)")


@dataclasses.dataclass(frozen=True)
class FakeBackendConfig:
    """The fast deterministic stand-in trainer (``backend = "fake"``) used by tests/benchmarks."""

    delay_s: float = 0.0
    """Sleep per chunk, seconds, to mimic training time."""
    fail: tuple[str, ...] = ()
    """Candidate ids whose training raises (to exercise failure handling)."""
    diverge: tuple[str, ...] = ()
    """Candidate ids whose training reports half its episodes as physics divergences."""
    steps: int = 64
    """Control steps per fake evaluation episode."""


#: The value each key had before it existed, for configs saved before then: a run saved before
#: ``t_scale`` mutated w_t additively; one saved before ``ppo.spatial_coef`` trained without
#: CAPS's spatial term. A missing key must not take today's default, which may differ, or a
#: resumed run would train its remaining candidates on another recipe without a word.
BEFORE_THE_KEY: dict = {"t_scale": "additive", "ppo": {"spatial_coef": 0.0, "spatial_sigma": 0.05}}


def saved_defaults(saved: dict) -> dict:
    """``saved`` (a run.json config) with :data:`BEFORE_THE_KEY`'s values for the keys it
    lacks (nested sections too)."""
    return _fill(BEFORE_THE_KEY, saved)


def _fill(before: dict, saved: dict) -> dict:
    out = {**saved}
    for key, old in before.items():
        if isinstance(old, dict):
            if isinstance(saved.get(key), dict):
                out[key] = _fill(old, saved[key])
        elif key not in saved:
            out[key] = old
    return out


@dataclasses.dataclass(frozen=True)
class SearchConfig:
    """A reward-mutation experiment: what is mutated, how candidates are trained and evaluated."""

    baseline: RewardWeights = RewardWeights()
    """Baseline reward weights; w_a stays fixed, w_t and w_e are mutated."""
    sigma_t: float = LOG_DECADE_HALF
    """Standard deviation of the w_t mutation: natural-log units (``t_scale = "log"``, the
    default: ln(10) / 2 = 1.15 spreads the 5 x 5 grid's w_t over 1/10 to 10 x the baseline,
    1, 3.2, 10, 32 and 100 s) or seconds (``"additive"``)."""
    t_scale: str = "log"
    """How w_t is mutated: ``log``, ``w_t * exp(N(0, sigma_t^2))``, Gaussian noise on log w_t,
    or ``additive``, the paper's literal ``w_t + N(0, sigma_t^2)`` (``evorew.search.mutation``).
    The default is ``log`` because w_t is a time scale: on this task the return-optimal pour
    moves between w_t of about 1 s and 100 s, and an additive Gaussian around the baseline
    either stays on the flat part (the first grid, 1-7 s around 4 s, where every w_t prefers the
    arm's fastest useful pour) or crosses zero (BENCHMARKS.md, "Session 9"). Runs saved before
    this key existed were additive, and read back so (:meth:`from_saved`)."""
    sigma_e: float = 0.25
    """Standard deviation of the w_e mutation."""
    grid_z: tuple[float, ...] = (-2.0, -1.0, 0.0, 1.0, 2.0)
    """Grid points per mutated weight as z-scores of its Gaussian: w = baseline + z * sigma.
    The default gives the paper's baseline plus two values below and two above (5 x 5 grid);
    quantiles q convert with :func:`evorew.search.mutation.z_from_quantiles`."""
    bound_rule: str = "reflect"
    """What to do with a mutated weight below its bound: ``reflect`` (2 * bound - w) or
    ``clip`` (bound). Every adjustment is reported and logged in run.json."""
    min_w_t: float = 0.1
    """Smallest allowed w_t, seconds (w_t must be > 0; w_e's bound is 0)."""
    seeds: tuple[int, ...] = (0, 1, 2)
    """Training seeds; the grid trains every configuration once per seed (paper: 3)."""
    eval_episodes: int = 10
    """Evaluation episodes per trained policy (paper: 10)."""
    eval_seed: int = 12345
    """Seed of the evaluation episodes, the same for every policy (common initial states)."""
    noise_check: bool = True
    """Evaluate every policy a second time over the same episodes with the exploration noise
    it was trained with (``Checkpoint.policy(deterministic=False)``), and store its fill and
    return beside the mean action's (``sampled_poured_mean``, ``sampled_return_mean``,
    ``eval_return_mean``). PPO optimises the noisy policy, the labels describe its mean: where
    the two part, the report says so (:func:`evorew.record.report.noise_gaps`). On the pour
    they part at slow pours held at the lip, where a dithered glass pours more than a still
    one (BENCHMARKS.md, session 20). Costs ``eval_episodes`` more episodes per policy."""
    population: int = 25
    """Candidates trained in lockstep per chunk (and explore's children per generation)."""
    chunk_size: int = 0
    """Candidates per executor task; 0 means ``population``."""
    seed: int = 0
    """Master seed of explore mode (mutations, parent selection, training seeds)."""
    selection: str = "novelty"
    """Explore parent selection: ``novelty`` (most novel behaviour), ``uniform`` or ``elitist``
    (highest credited poured fraction minus spilled fraction)."""
    novelty_k: int = 5
    """Neighbours of the k-nearest-neighbour novelty."""
    archive_threshold: float = 1.0
    """A candidate joins the skill archive when its novelty (standardised feature units)
    exceeds this, or when its label is new."""
    inherit_prob: float = 0.5
    """Explore: probability that a child fine-tunes its parent's policy instead of training
    from scratch."""
    finetune_fraction: float = 0.25
    """Share of the per-candidate training budget (``ppo.total_env_steps``) a fine-tuned child
    trains for."""
    executor: str = "local"
    """``local`` (in process) or ``ray``."""
    address: str = ""
    """Ray cluster address to join (``ray`` executor); empty starts a local Ray."""
    ray_num_cpus: int = 2
    """CPUs of a locally started Ray (ignored when joining a cluster)."""
    ray_cpus_per_task: float = 1.0
    """CPUs Ray reserves per chunk task."""
    ray_gpus_per_task: float = 0.0
    """GPUs Ray reserves per chunk task."""
    max_in_flight: int = 0
    """Chunks run at once by the ray executor; 0 means as many as the cluster fits."""
    fault_retries: int = 2
    """Times a chunk lost to an infrastructure fault (its Ray worker killed, out of memory, its
    node lost) is run again, with the same jobs and seeds, before its candidates are marked
    failed. A candidate that fails for its own reasons (a training error, non-finite metrics,
    diverged physics) is not retried; ``evorew resume --retry-failed`` retrains those."""
    physics_threads: int = 0
    """Threads that step a chunk's simulations (``mujoco.batch``); 0: every CPU of this machine
    with the local executor, ``ray_cpus_per_task`` in a Ray task. Results do not depend on it."""
    max_diverged_share: float = 0.1
    """A candidate fails when more than this share of its training episodes, or of its
    evaluation episodes, hit a physics divergence (the env resets those; a few are tolerated)."""
    init_from: str = ""
    """A policy checkpoint (``candidates/<id>/checkpoint.npz`` of any run, or
    ``assets/baseline_pour.npz``: the shipped one from any directory, unless a file of that
    name is there; :func:`evorew.resources.resolve`) that every candidate without a parent
    starts from and fine-tunes for the full ``ppo.total_env_steps``: reward mutation around a
    learnt pour instead of from scratch. Empty trains from scratch (the paper's setup)."""
    start_weights: tuple[tuple[float, float], ...] = ()
    """Explore: (w_t, w_e) pairs that generation 0 starts from after the baseline: its
    candidates 1, 2, ... take them in turn, exactly, and once they are used up, Gaussian
    mutations of them in turn. Empty: generation 0 mutates the baseline. ``evorew explore
    --from-atlas RUN`` fills it with the atlas's label boundaries."""
    backend: str = "ppo"
    """Trainer/evaluator: ``ppo`` (the real JAX PPO on the MuJoCo task) or ``fake`` (tests)."""
    budget: BudgetConfig = BudgetConfig()
    """When to stop."""
    fake: FakeBackendConfig = FakeBackendConfig()
    """Settings of the fake backend."""
    task: TaskConfig = TaskConfig()
    """The pouring task (evorew.pour.config.TaskConfig)."""
    ppo: PPOConfig = POUR_BASELINE
    """The learner (evorew.ppo.config.PPOConfig); defaults to the settings that learn the
    baseline pour (``POUR_BASELINE``)."""

    def __post_init__(self) -> None:
        def need(cond: bool, msg: str) -> None:
            if not cond:
                raise ValueError(f"SearchConfig: {msg}")

        need(self.sigma_t >= 0 and self.sigma_e >= 0, "sigma_t and sigma_e must be >= 0")
        need(len(self.grid_z) >= 1, "grid_z needs at least one z-score")
        need(len(set(self.grid_z)) == len(self.grid_z), f"grid_z has duplicates: {self.grid_z}")
        need(
            self.bound_rule in RULES, f"bound_rule must be one of {RULES}, got {self.bound_rule!r}"
        )
        need(self.min_w_t > 0, "min_w_t must be > 0")
        need(
            self.t_scale in T_SCALES,
            f"t_scale must be one of {T_SCALES}, got {self.t_scale!r}",
        )
        need(len(self.seeds) >= 1, "seeds needs at least one seed")
        need(len(set(self.seeds)) == len(self.seeds), f"seeds has duplicates: {self.seeds}")
        need(self.eval_episodes >= 1, "eval_episodes must be >= 1")
        need(
            isinstance(self.noise_check, bool),
            f"noise_check must be true or false, got {self.noise_check!r}",
        )
        need(self.population >= 1, "population must be >= 1")
        need(self.chunk_size >= 0, "chunk_size must be >= 0 (0 = population)")
        need(self.physics_threads >= 0, "physics_threads must be >= 0 (0 = every CPU)")
        need(
            type(self.fault_retries) is int and self.fault_retries >= 0,
            f"fault_retries must be an int >= 0 (0 = never retry), got {self.fault_retries!r}",
        )
        need(
            self.selection in SELECTIONS,
            f"selection must be one of {SELECTIONS}, got {self.selection!r}",
        )
        need(self.novelty_k >= 1, "novelty_k must be >= 1")
        need(0 <= self.inherit_prob <= 1, "inherit_prob must be in [0, 1]")
        need(0 < self.finetune_fraction <= 1, "finetune_fraction must be in (0, 1]")
        need(
            self.executor in EXECUTORS,
            f"executor must be one of {EXECUTORS}, got {self.executor!r}",
        )
        need(self.backend in BACKENDS, f"backend must be one of {BACKENDS}, got {self.backend!r}")
        for pair in self.start_weights:
            need(
                len(pair) == 2 and pair[0] >= self.min_w_t and pair[1] >= 0,
                f"start_weights needs (w_t, w_e) pairs with w_t >= min_w_t = {self.min_w_t} "
                f"and w_e >= 0, got {pair!r}",
            )
        object.__setattr__(
            self, "start_weights", tuple((float(t), float(e)) for t, e in self.start_weights)
        )
        object.__setattr__(self, "grid_z", tuple(float(z) for z in self.grid_z))
        object.__setattr__(self, "seeds", tuple(int(s) for s in self.seeds))

    @classmethod
    def from_saved(cls, saved: dict) -> SearchConfig:
        """The config a run saved in run.json. A run saved before ``t_scale`` existed mutated
        w_t additively (the default was then ``additive`` with sigma_t in seconds), so a saved
        config without the key reads back ``additive``, not today's default."""
        return from_dict(cls, saved_defaults(saved))

    def grid(self) -> Grid:
        """The structured grid of these settings (baseline, sigmas, z-scores, bound rule)."""
        return make_grid(
            self.baseline,
            self.sigma_t,
            self.sigma_e,
            self.grid_z,
            self.bound_rule,
            self.min_w_t,
            self.t_scale,
        )

    @property
    def chunk(self) -> int:
        """Effective chunk size."""
        return self.chunk_size or self.population
