"""The PPO learner's configuration: one frozen dataclass, validated on construction."""

from __future__ import annotations

import dataclasses
from typing import Any

#: Hidden-layer activations the networks accept.
ACTIVATIONS = ("tanh", "relu", "elu", "silu")
#: Learning-rate schedules: ``linear`` anneals to 0 over the run, ``constant`` keeps ``lr``,
#: ``anneal`` keeps it until the noise anneal starts and then falls to 0 by the run's end,
#: ``adaptive`` follows the policy's KL divergence per update (see ``PPOConfig.lr_schedule``).
LR_SCHEDULES = ("linear", "constant", "anneal", "adaptive")
#: The bounds of the ``adaptive`` learning rate (rsl_rl's).
ADAPTIVE_LR_RANGE = (1e-5, 1e-2)

#: Which policy a run hands back: the best by its training return, or the last.
KEEP = ("best", "last")

#: Fields that decide the shapes and meaning of the network parameters; a checkpoint can only
#: initialise a learner whose config agrees on these.
ARCHITECTURE_FIELDS = (
    "actor_hidden",
    "critic_hidden",
    "activation",
    "normalize_obs",
    "privileged_critic",
)


@dataclasses.dataclass(frozen=True)
class PPOConfig:
    """Hyperparameters of population PPO (defaults follow CleanRL's ``ppo_continuous_action``).

    Every member of a population uses the same config; only the reward weights and seeds differ.
    """

    envs_per_member: int = 16
    """E: parallel environments per member; the VecEnv holds P * E envs."""
    rollout_steps: int = 128
    """T: control steps collected per env between updates (batch per member = E * T)."""
    epochs: int = 4
    """Passes over each rollout batch per update."""
    minibatches: int = 4
    """Minibatches per epoch; E * T must be divisible by it."""
    gamma: float = 0.99
    """Discount factor per control step, in (0, 1]."""
    gae_lambda: float = 0.95
    """GAE lambda, in [0, 1]."""
    clip_eps: float = 0.2
    """PPO ratio clip epsilon (> 0); also the value clip range when ``clip_value_loss``."""
    clip_value_loss: bool = True
    """Clip the value prediction to ``old_value +- clip_eps`` (CleanRL's ``clip_vloss``)."""
    vf_coef: float = 0.5
    """Weight of the value loss (>= 0)."""
    ent_coef: float = 0.0
    """Weight of the entropy bonus (>= 0)."""
    lr: float = 3e-4
    """Adam learning rate at the start of training (> 0)."""
    lr_schedule: str = "linear"
    """``linear`` (anneal to 0 over ``total_env_steps``), ``constant``, ``anneal`` (constant for
    the first ``anneal_start`` of the run, where the noise anneal begins, then linear to 0 at
    its end: once the noise is small the policy gradient has lost its direction,
    ``benchmarks/gradient_snr.py``, and a step of constant size walks the policy; under
    ``constant`` the KL per update at the final noise is 3.6x what it is before the anneal,
    with a fifth of the samples clipped; with ``anneal`` it is 1.4x, but on the pour the rubric
    count stays where it was, 36 of 60 episodes against 35, because the policies that fail are
    lost during the anneal itself, BENCHMARKS.md "Session 15"), or ``adaptive``: the
    KL-adaptive rate of rsl_rl (Rudin et al., CoRL 2021; the PPO of Isaac Lab's task configs,
    ``schedule="adaptive"``, ``desired_kl=0.01``), starting at ``lr``: before every minibatch
    step, the rate is divided by 1.5 when that minibatch's KL divergence from the rollout's
    policy exceeds ``2 desired_kl`` and multiplied by 1.5 when it is below ``desired_kl / 2``,
    within :data:`ADAPTIVE_LR_RANGE`. The step's size then follows the policy's noise, which the
    anneal shrinks a hundredfold. On the pour (``desired_kl=0.005``) it learnt slower and did not
    stop the drift after the anneal: 6 of 60 rubric episodes against 38 for ``constant``
    (BENCHMARKS.md, "Session 12"). After the anneal the gradient has lost its direction
    (``benchmarks/gradient_snr.py``), and a step of constant KL still moves the policy."""
    desired_kl: float = 0.01
    """The KL divergence per update the ``adaptive`` schedule aims at (> 0)."""
    max_grad_norm: float = 0.5
    """Clip the global gradient norm to this (> 0)."""
    normalize_advantages: bool = True
    """Standardise advantages per minibatch."""
    actor_hidden: tuple[int, ...] = (64, 64)
    """Hidden layer widths of the actor MLP."""
    critic_hidden: tuple[int, ...] = (64, 64)
    """Hidden layer widths of the critic MLP."""
    privileged_critic: bool = False
    """Asymmetric actor-critic (Pinto et al., RSS 2018): the critic also sees the env's
    critic-only state (``VecEnv.critic_state``; for the pour, the liquid left in the glass, the
    credit so far, the episode's drawn liquid and container and the slosh,
    ``evorew.pour.batch.BatchEnv.critic_state``), which the policy does not observe. Only
    training uses it: the actor, the checkpoint's policy and everything evaluated act on the
    observation alone. False: the critic sees what the policy sees."""
    activation: str = "tanh"
    """Hidden activation, one of :data:`ACTIVATIONS`."""
    init_log_std: float = 0.0
    """Initial log standard deviation of the Gaussian policy (state independent, per action)."""
    final_log_std: float | None = None
    """If set, the policy's log standard deviation is capped after every update by a ceiling
    that stays at ``init_log_std`` for the first ``anneal_start`` of the run, falls linearly
    to this by ``anneal_end`` and stays there (the log-std stays learnt below it), so that the
    last rollouts act almost as the deterministic policy that is evaluated and shipped, while
    the learning rate is still large enough to adapt the pour to the smaller noise; None: no
    cap (CleanRL). The pour recipe (``POUR_BASELINE``) anneals to -2.9 (std 0.055), with the
    spatial term: over four seeds 82 of 120 rubric episodes met against 64 for the first
    recipe's -4.5 without it; a constant -2.9 from the start never found the fast pour
    (BENCHMARKS.md, "Session 16" and "Session 17")."""
    anneal_start: float = 0.0
    """Share of the run, in [0, 1), before the ``final_log_std`` ceiling starts to fall."""
    anneal_end: float = 1.0
    """Share of the run, in (``anneal_start``, 1], at which the ceiling reaches
    ``final_log_std``."""
    noise_correlation: float = 0.0
    """Temporal correlation of the exploration noise, in [0, 1): the action is ``mean + std * z``
    with ``z_t = c * z_{t-1} + sqrt(1 - c^2) * xi_t`` (``xi`` white, ``z`` stays N(0, 1) per
    step), a first-order low-pass of white noise with a time constant of ``-dt / ln(c)``. 0 is
    CleanRL's white noise. The log-probabilities are those of the per-step N(mean, std), as in
    colored-noise PPO (Hollenstein, Martius & Piater, "Colored Noise in PPO", AAAI 2024); smooth
    exploration spares the robot the jitter that white noise asks of it (Raffin, Kober & Stulp,
    "Smooth Exploration for Robotic Reinforcement Learning", CoRL 2021)."""
    smooth_coef: float = 0.0
    """Weight (>= 0) of a temporal smoothness term on the policy, as in CAPS (Mysore, Mabsout,
    Mancuso & Saenko, "Regularizing Action Policies for Smooth Control with Reinforcement
    Learning", ICRA 2021, L_T): ``smooth_coef * mean ||mu(s_t) - mu(s_{t+1})||`` over
    consecutive steps of one episode, added to the loss. It regularises the learner, not the
    reward: where the reward prices nothing (after the pour, at a small w_t everything but
    the effort, and the effort of moving a glass slowly is within 0.2 % of holding it still;
    BENCHMARKS.md) the unregularised mean drifts and the glass creeps or waves; the term
    keeps it still there, and elsewhere trades a little against the surrogate.
    On the pour it did not keep the end still: at 1.0 it broke the slow pour (session 8), and
    at 0.2 on the default recipe 22 of 60 evaluation episodes still failed *at rest*, against
    21 without it (BENCHMARKS.md, "Session 13"). What moves those glasses is not the time
    input but the policy's feedback on its own pose (``benchmarks/late_motion.py``,
    "Session 14"). 0: off (CleanRL)."""
    spatial_coef: float = 0.0
    """Weight (>= 0) of CAPS's spatial smoothness term (Mysore et al. 2021, L_S):
    ``spatial_coef * mean ||mu(s) - mu(s + e)||``, ``e ~ N(0, spatial_sigma^2)`` in the
    normalised observation, drawn once per update. It lowers the policy's gain on what it
    observes. On the pour, the glasses that fail *at rest* are moved by the closed loop of the
    policy with its own pose (holding its joint-position input from 6 s on stops them), and
    their policies have the largest gains on it (``benchmarks/late_motion.py``, BENCHMARKS.md
    "Session 14"); a loop of lower gain settles. At 1.0 on the default recipe (w_t 1, 10,
    100 s; seeds 0, 1, 2) 10 of 90 evaluation episodes failed *at rest*, against 21 without
    it, and 53 of 90 met the rubric, against 45; the fill still drifts late on some seeds.
    ``POUR_BASELINE`` sets it to 1.0. 0: off (CleanRL)."""
    spatial_sigma: float = 0.05
    """Std of the perturbation ``e`` of ``spatial_coef``, in normalised observation units
    (the running-std scale the policy sees)."""
    scale_rewards: bool = True
    """Divide rewards by the running std of the discounted return (per member, CleanRL/gym)."""
    reward_clip: float = 10.0
    """Clip scaled rewards to +- this (> 0; only with ``scale_rewards``)."""
    reward_std_floor: float = 0.1
    """Reward scaling never divides by less than this (>= 0): early in a pour run every return
    is a tiny effort penalty, whose std (~1e-4) would otherwise blow it up into noise."""
    normalize_obs: bool = True
    """Normalise observations by a running mean/var (Welford, per member)."""
    obs_clip: float = 10.0
    """Clip normalised observations to +- this (> 0; only with ``normalize_obs``)."""
    total_env_steps: int = 1_000_000
    """Env steps per member for the whole run; rounded down to whole updates (>= E * T)."""
    keep: str = "best"
    """Which policy a member hands back, one of :data:`KEEP`: ``best``, the one that acted in
    the ``keep_window`` updates whose training episodes returned the most on average (PPO can
    learn a pour and drift off it later in the run; BENCHMARKS.md), or ``last``, the final
    update's."""
    keep_window: int = 5
    """Updates averaged when ``keep="best"`` compares returns (at least 1); at the pour's
    settings one update finishes ~16 episodes per member."""

    def __post_init__(self) -> None:
        def bad(name: str, need: str) -> ValueError:
            return ValueError(f"PPOConfig.{name} must be {need}, got {getattr(self, name)!r}")

        ints = (
            "envs_per_member",
            "rollout_steps",
            "epochs",
            "minibatches",
            "total_env_steps",
            "keep_window",
        )
        for name in ints:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise bad(name, "a positive int")
        if self.reward_std_floor < 0:
            raise ValueError(
                f"PPOConfig.reward_std_floor must be >= 0, got {self.reward_std_floor}"
            )
        for name in ("clip_eps", "lr", "max_grad_norm", "reward_clip", "obs_clip", "spatial_sigma"):
            if not _is_num(getattr(self, name)) or getattr(self, name) <= 0:
                raise bad(name, "a positive number")
        for name in ("vf_coef", "ent_coef", "smooth_coef", "spatial_coef"):
            if not _is_num(getattr(self, name)) or getattr(self, name) < 0:
                raise bad(name, "a number >= 0")
        if not _is_num(self.gamma) or not 0 < self.gamma <= 1:
            raise bad("gamma", "in (0, 1]")
        if not _is_num(self.gae_lambda) or not 0 <= self.gae_lambda <= 1:
            raise bad("gae_lambda", "in [0, 1]")
        if not _is_num(self.init_log_std):
            raise bad("init_log_std", "a number")
        if self.final_log_std is not None and (
            not _is_num(self.final_log_std) or self.final_log_std > self.init_log_std
        ):
            raise bad("final_log_std", "None or a number <= init_log_std")
        if self.final_log_std is not None and self.keep == "best":
            raise ValueError(
                "PPOConfig: keep='best' with final_log_std set would compare returns earned "
                "under different noise and hand back a policy from before the anneal "
                "(BENCHMARKS.md, baseline run 12); use keep='last'"
            )
        if not _is_num(self.anneal_start) or not 0 <= self.anneal_start < 1:
            raise bad("anneal_start", "a number in [0, 1)")
        if not _is_num(self.anneal_end) or not self.anneal_start < self.anneal_end <= 1:
            raise bad("anneal_end", "a number in (anneal_start, 1]")
        if not _is_num(self.noise_correlation) or not 0 <= self.noise_correlation < 1:
            raise bad("noise_correlation", "a number in [0, 1) (0: white noise)")
        for name in ("actor_hidden", "critic_hidden"):
            v = tuple(getattr(self, name)) if isinstance(getattr(self, name), list) else None
            if v is not None:
                object.__setattr__(self, name, v)
            v = getattr(self, name)
            if not isinstance(v, tuple) or not all(
                isinstance(h, int) and not isinstance(h, bool) and h > 0 for h in v
            ):
                raise bad(name, "a tuple of positive ints (e.g. (64, 64))")
        if self.activation not in ACTIVATIONS:
            raise bad("activation", f"one of {ACTIVATIONS}")
        if self.lr_schedule not in LR_SCHEDULES:
            raise bad("lr_schedule", f"one of {LR_SCHEDULES}")
        if not self.desired_kl > 0:
            raise bad("desired_kl", "> 0")
        if self.keep not in KEEP:
            raise bad("keep", f"one of {KEEP}")
        for name in (
            "clip_value_loss",
            "normalize_advantages",
            "scale_rewards",
            "normalize_obs",
            "privileged_critic",
        ):
            if not isinstance(getattr(self, name), bool):
                raise bad(name, "a bool")
        if self.batch_size % self.minibatches:
            raise ValueError(
                f"PPOConfig: envs_per_member * rollout_steps = {self.batch_size} is not divisible "
                f"by minibatches = {self.minibatches}; change one of them"
            )
        if self.total_env_steps < self.batch_size:
            raise ValueError(
                f"PPOConfig.total_env_steps = {self.total_env_steps} is less than one update "
                f"(envs_per_member * rollout_steps = {self.batch_size}); raise it"
            )

    # -- derived sizes, computed once ---------------------------------------------------------
    @property
    def batch_size(self) -> int:
        """Samples per member per update, E * T."""
        return self.envs_per_member * self.rollout_steps

    @property
    def minibatch_size(self) -> int:
        return self.batch_size // self.minibatches

    @property
    def num_updates(self) -> int:
        """Updates in a run: ``total_env_steps // (E * T)``."""
        return self.total_env_steps // self.batch_size

    def scaled(self, fraction: float) -> PPOConfig:
        """This config with the training budget scaled by ``fraction`` in (0, 1] (a fine-tune
        trains a share of it): ``total_env_steps`` rounded, and at least one update."""
        if not 0 < fraction <= 1:
            raise ValueError(f"a training budget fraction must be in (0, 1], got {fraction}")
        if fraction == 1:
            return self
        steps = max(self.batch_size, int(round(self.total_env_steps * fraction)))
        return dataclasses.replace(self, total_env_steps=steps)

    def log_std_ceiling(self, update: int) -> float | None:
        """The cap on the log-std after update ``update`` (0-based) of :attr:`num_updates`
        (``final_log_std``), None when uncapped."""
        if self.final_log_std is None:
            return None
        done = min(1.0, (update + 1) / self.num_updates)
        span = self.anneal_end - self.anneal_start
        frac = min(1.0, max(0.0, (done - self.anneal_start) / span))
        return self.init_log_std + (self.final_log_std - self.init_log_std) * frac

    def architecture(self) -> dict[str, Any]:
        """The fields in :data:`ARCHITECTURE_FIELDS` (what a checkpoint must agree on)."""
        return {k: getattr(self, k) for k in ARCHITECTURE_FIELDS}

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable dict (tuples become lists); :meth:`from_dict` inverts it."""
        d = dataclasses.asdict(self)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PPOConfig:
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"PPOConfig: unknown fields {sorted(unknown)}")
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})

    def replace(self, **changes: Any) -> PPOConfig:
        return dataclasses.replace(self, **changes)


def _is_num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and v == v and abs(v) < 1e300


#: The hyper-parameters that learn the baseline pour from scratch, from upright
#: (benchmarks/baseline_pour.py, BENCHMARKS.md): a large batch (32 envs x 128 steps per update) and
#: a small learning rate keep advantage noise from drowning the pour signal; an asymmetric critic
#: (``privileged_critic``: it sees the liquid left, the drawn liquid and the slosh, which the
#: policy does not) meters the pour (session 7: spill at w_t = 1 s from 0.44 to 0.09); a small
#: action noise (std 0.14) explores the pour for the first 960k steps (30 %) and is then annealed
#: to std 0.055 by 1.36M (42.5 %), at a constant learning rate, so that the policy can relearn the
#: pour it loses with its noise (the weir flow is convex in the tilt, so a noisy pour runs more
#: than its mean; sessions 9-10: at the baseline w_t = 10 s seeds 0 and 1 meet the rubric in 10/10
#: episodes each, against 3/10 and 10/10 under a linear decay); CAPS's spatial term
#: (``spatial_coef`` 1.0) lowers the policy's gain on its own pose, which kept glasses moving after
#: the pour. The anneal stops at -2.9 rather than the first recipe's -4.5 (std 0.011): over seeds
#: 0-3 at w_t = 1, 10, 100 s, 82 of 120 rubric episodes and 8 of 12 policies at >= 8/10 against 64
#: and 3, w_t = 10 s met on 5 of 5 seeds against 1 of 4, and effort's lever (where the glass waits)
#: is learnt only once the noise is small (BENCHMARKS.md, sessions 16-18); the last policy is kept
#: (a return earned under more noise says little about the mean); no discount (gamma = 1): an
#: episode is a fixed 10 s with the time observed, so the reward's own exp(-t / w_t) is the only
#: time preference, set by the weight the paper mutates (gamma = 0.99 per 40 ms step would add a 4
#: s discount horizon of its own). The advantages are Monte-Carlo (GAE lambda = 1, Schulman et al.
#: 2016: lambda trades the critic's bias for variance): at 0.95 the critic's bootstrapped errors in
#: the wait after the pour pushed where the glass waits more than the effort term did
#: (benchmarks/gradient_snr.py, session 18), and the low noise is held for the second half of the
#: run (1.84M steps), where the pour's last few grams and the wait are refined: over seeds 0-2 at
#: w_t 1, 10, 100 s and w_e 0, 1 (the 1.6M-step lambda-1 policies trained on for 1.6M steps at the
#: low noise, the schedule this one runs in one go), 107 of 110 rubric episodes and 11 of 11
#: policies at >= 8/10, against 61 and 4 for lambda 0.95 at 1.6M steps (BENCHMARKS.md, session
#: 19). From scratch on seeds 0 and 1, w_t = 1 and 10 s and w_e = 0 and 1 met 10 of 10 and w_t =
#: 100 s 5 and 6 of 10: its slow pour's mean action pours less than the noisy policy trained
#: (BENCHMARKS.md, session 20); on seeds 2 and 3, 8 and 7 of 10 (session 21). 3.2M steps are
#: 12,800 episodes of 10 s.
POUR_BASELINE = PPOConfig(
    envs_per_member=32,
    rollout_steps=128,
    epochs=4,
    minibatches=4,
    gamma=1.0,
    lr=1e-4,
    lr_schedule="constant",
    privileged_critic=True,
    gae_lambda=1.0,
    init_log_std=-2.0,
    final_log_std=-2.9,
    anneal_start=0.3,
    anneal_end=0.425,
    spatial_coef=1.0,
    keep="last",
    total_env_steps=3_200_000,
)
