"""The train config (``phantom-mmac train --config FILE.yaml``, the shipped
``phantom_mmac/train/configs/<task>_<algo>.yaml``) as pydantic models.

A resolved config is one model of :data:`CONFIGS` (by algorithm), every key present. A file is
any subset of those keys, merged over the shipped file of the task and algorithm (then the
command-line flags); :func:`file_json_schema` is the JSON Schema of such a file. The ``env``
section is the task's env's keyword arguments, checked by its constructor when the run is
built. The ``algo`` section is Stable-Baselines3's constructor arguments (a key left out takes
SB3's default); those the runner sets itself — ``env``, ``seed``, ``device``, ``verbose``,
``tensorboard_log``, the action noise and buffer classes — are not keys.

YAML note: ``3e-4`` without a decimal point is a *string* in YAML 1.1; write ``3.0e-4``.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import Field, Strict, Tag
from pydantic.json_schema import GenerateJsonSchema

from phantom_mmac.schemas._base import FileModel, by_type

#: activation functions ``policy_kwargs.activation_fn`` takes by name (torch.nn classes)
ACTIVATIONS = ("tanh", "relu", "elu", "leaky_relu", "silu", "gelu")

Count = Annotated[int, Field(ge=1)]
Seed = Annotated[int, Field(ge=0, description="root seed (integer >= 0)")]
Positive = Annotated[float, Field(gt=0)]
Fraction = Annotated[float, Field(ge=0, le=1)]
Widths = Annotated[list[Count], Field(min_length=1)]


NetArch = Annotated[
    Annotated[Widths, Tag("widths")]
    | Annotated[dict[Literal["pi", "vf", "qf"], Widths], Tag("per_net")],
    by_type((dict, "per_net"), default="widths"),
    Field(description="hidden layer widths (integers >= 1), or {pi, vf, qf} lists of them"),
]
TrainFreq = Annotated[
    Annotated[Count, Tag("steps")]
    # YAML's [n, unit] as the tuple SB3 takes (lax: a list; its items still strict)
    | Annotated[tuple[Count, Literal["step", "episode"]], Tag("pair"), Strict(False)],
    by_type((list, "pair"), default="steps"),
    Field(description="update every n vector steps (integer >= 1), or [n, 'step' | 'episode']"),
]
EntCoef = Annotated[
    Annotated[float, Tag("number")]
    | Annotated[str, Field(pattern=r"^auto(_[0-9]*\.?[0-9]+([eE][-+]?[0-9]+)?)?$"), Tag("auto")],
    by_type((str, "auto"), default="number"),
    Field(description="entropy weight: a number, 'auto' or 'auto_<initial value > 0>'"),
]
TargetEntropy = Annotated[
    Annotated[float, Tag("number")] | Annotated[Literal["auto"], Tag("auto")],
    by_type((str, "auto"), default="number"),
    Field(description="entropy target (nats per action): a number or 'auto' (-action dim)"),
]


class PolicyKwargs(FileModel):
    """``policy_kwargs`` of the SB3 policy: the keys of the policy classes the algorithms use
    (the policy's constructor refuses one its class does not take)."""

    net_arch: NetArch | None = Field(None, description="hidden layer widths; null: SB3's")
    activation_fn: Literal[ACTIVATIONS] = Field(  # type: ignore[valid-type]
        None, description="activation of the hidden layers (a torch.nn class by name)"
    )
    log_std_init: float = Field(None, description="initial log std of the actions")
    ortho_init: bool = Field(None, description="orthogonal initialisation (PPO)")
    use_sde: bool = Field(None, description="gSDE (SAC writes the algorithm's here)")
    full_std: bool = Field(None, description="a full std matrix with gSDE")
    use_expln: bool = Field(None, description="expln instead of exp for gSDE")
    squash_output: bool = Field(None, description="tanh on the actions with gSDE")
    clip_mean: float = Field(None, gt=0, description="clip of the mean with gSDE (SAC)")
    share_features_extractor: bool = Field(None, description="actor and critic share")
    n_critics: int = Field(None, ge=1, description="critic networks (SAC, TD3, >= 1)")
    normalize_images: bool = Field(None, description="scale image observations")
    optimizer_kwargs: dict[str, Any] | None = Field(None, description="torch optimizer kwargs")


class _AlgoArgs(FileModel):
    policy: Literal["MlpPolicy"] = Field("MlpPolicy", description="the SB3 policy class")
    learning_rate: Positive = Field(None, description="optimizer step size (> 0)")
    batch_size: Count = Field(None, description="minibatch size (samples, >= 1)")
    gamma: Fraction = Field(None, description="discount factor per env step, in [0, 1]")
    stats_window_size: Count = Field(None, description="episodes in the logged averages")
    policy_kwargs: PolicyKwargs | None = Field(None, description="the policy's arguments")


class PPOArgs(_AlgoArgs):
    """Arguments of ``stable_baselines3.PPO``."""

    n_steps: Count = Field(None, description="env steps per env per rollout (>= 1)")
    n_epochs: Count = Field(None, description="passes over each rollout (>= 1)")
    gae_lambda: Fraction = Field(None, description="GAE bias/variance trade-off, in [0, 1]")
    clip_range: Positive = Field(None, description="clip of the policy ratio (> 0)")
    clip_range_vf: Positive | None = Field(None, description="value clip (> 0); null: none")
    normalize_advantage: bool = Field(None, description="normalize the advantages")
    ent_coef: float = Field(None, ge=0, description="entropy bonus weight (>= 0)")
    vf_coef: float = Field(None, ge=0, description="value loss weight (>= 0)")
    max_grad_norm: Positive = Field(None, description="gradient norm clip (> 0)")
    use_sde: bool = Field(None, description="generalized state-dependent exploration")
    sde_sample_freq: int = Field(
        None, ge=-1, description="env steps between gSDE noise draws (-1: once per rollout)"
    )
    rollout_buffer_kwargs: dict[str, Any] | None = Field(None, description="buffer kwargs")
    target_kl: Positive | None = Field(None, description="stop an update at this KL (> 0)")


class _OffPolicyArgs(_AlgoArgs):
    buffer_size: Count = Field(None, description="replay buffer capacity (transitions, >= 1)")
    learning_starts: int = Field(None, ge=0, description="env steps before learning (>= 0)")
    tau: Fraction = Field(None, description="target network soft update, in [0, 1]")
    train_freq: TrainFreq = None
    gradient_steps: int = Field(
        None, ge=-1, description="gradient steps per update (>= 1; -1: as many as env steps)"
    )
    replay_buffer_kwargs: dict[str, Any] | None = Field(None, description="buffer kwargs")
    optimize_memory_usage: bool = Field(None, description="SB3's memory-efficient buffer")
    n_steps: Count = Field(None, description="n-step returns (env steps, >= 1)")


class _ContinuousArgs(_OffPolicyArgs):
    action_noise_sigma: float = Field(
        None, ge=0, description="Gaussian exploration noise (units of the action bound, >= 0)"
    )


class SACArgs(_ContinuousArgs):
    """Arguments of ``stable_baselines3.SAC``, and the Gaussian action noise."""

    ent_coef: EntCoef = None
    target_update_interval: Count = Field(None, description="gradient steps per target update")
    target_entropy: TargetEntropy = None
    use_sde: bool = Field(None, description="generalized state-dependent exploration")
    sde_sample_freq: int = Field(
        None, ge=-1, description="env steps between gSDE noise draws (-1: once per rollout)"
    )
    use_sde_at_warmup: bool = Field(None, description="gSDE before learning starts")


class TD3Args(_ContinuousArgs):
    """Arguments of ``stable_baselines3.TD3``, and the Gaussian action noise."""

    policy_delay: Count = Field(None, description="critic updates per actor update (>= 1)")
    target_policy_noise: float = Field(
        None, ge=0, description="target smoothing noise (units of the action bound, >= 0)"
    )
    target_noise_clip: float = Field(None, ge=0, description="clip of that noise (>= 0)")


class DQNArgs(_OffPolicyArgs):
    """Arguments of ``stable_baselines3.DQN``."""

    target_update_interval: Count = Field(None, description="env steps per target update")
    exploration_fraction: Fraction = Field(
        None, description="share of the training over which epsilon decays, in [0, 1]"
    )
    exploration_initial_eps: Fraction = Field(None, description="initial epsilon, in [0, 1]")
    exploration_final_eps: Fraction = Field(None, description="final epsilon, in [0, 1]")
    max_grad_norm: Positive = Field(None, description="gradient norm clip (> 0)")


class Normalize(FileModel):
    """SB3's ``VecNormalize`` of observations and rewards."""

    norm_obs: bool = Field(description="normalize the observations")
    norm_reward: bool = Field(description="normalize the rewards (training only)")
    clip_obs: float = Field(ge=0, description="clip of the normalized observations (>= 0)")
    clip_reward: float = Field(ge=0, description="clip of the normalized rewards (>= 0)")


class Eval(FileModel):
    """Evaluations during training on held-out seeds (keeps ``best/model.zip``)."""

    freq: int = Field(ge=0, description="env steps between evaluations (>= 0; 0: none)")
    n_episodes: Count = Field(description="episodes per evaluation (>= 1)")
    n_envs: Count = Field(description="plants of the evaluation env (>= 1)")
    seed: Seed
    deterministic: bool = Field(description="deterministic actions")


class FinalEval(FileModel):
    """The final evaluation (final, best and baseline agents) on further held-out seeds."""

    n_episodes: int = Field(ge=0, description="episodes per agent (>= 0; 0: none)")
    seed: Seed


class Checkpoint(FileModel):
    """Checkpoints to resume from."""

    freq: Count = Field(description="env steps between checkpoints (>= 1)")
    keep: Count = Field(description="checkpoints kept (>= 1)")


class _TrainConfig(FileModel):
    total_timesteps: Count = Field(description="environment steps over all envs (>= 1)")
    n_envs: Count = Field(description="plants stepped together (>= 1)")
    seed: Seed
    torch_threads: Count = Field(description="torch CPU threads (>= 1)")
    device: Literal["cpu", "cuda", "auto"] = Field(description="torch device")
    env: dict[str, Any] = Field(
        description="keyword arguments of the task's env, checked by its constructor"
    )
    normalize: Normalize | None = Field(description="VecNormalize; null: none")
    eval: Eval = Field(description="evaluations during training (best/model.zip)")
    final_eval: FinalEval = Field(description="the evaluation after training")
    checkpoint: Checkpoint = Field(description="checkpoints to resume from")


class PPOConfig(_TrainConfig):
    """A resolved train config with PPO."""

    algo: PPOArgs = Field(description="keyword arguments of stable_baselines3.PPO")


class SACConfig(_TrainConfig):
    """A resolved train config with SAC."""

    algo: SACArgs = Field(description="keyword arguments of stable_baselines3.SAC")


class TD3Config(_TrainConfig):
    """A resolved train config with TD3."""

    algo: TD3Args = Field(description="keyword arguments of stable_baselines3.TD3")


class DQNConfig(_TrainConfig):
    """A resolved train config with DQN."""

    algo: DQNArgs = Field(description="keyword arguments of stable_baselines3.DQN")


#: ``--algo`` name → the model of a resolved config with that algorithm
CONFIGS: dict[str, type[_TrainConfig]] = {
    "ppo": PPOConfig,
    "sac": SACConfig,
    "td3": TD3Config,
    "dqn": DQNConfig,
}


class TrainFile(_TrainConfig):
    """A train config file (``phantom-mmac train --config``): any subset of these keys,
    merged over the shipped ``configs/<task>_<algo>.yaml``, then the command-line flags."""

    algo: PPOArgs | SACArgs | TD3Args | DQNArgs = Field(
        description="keyword arguments of the algorithm's SB3 class (the one of --algo)"
    )


class _NothingRequired(GenerateJsonSchema):
    """A JSON Schema in which no key is required: a file gives any subset of them."""

    def field_is_required(self, field: Any, total: bool) -> bool:
        return False


def file_json_schema() -> dict[str, Any]:
    """The JSON Schema of a train config file (:class:`TrainFile`, no key required)."""
    return TrainFile.model_json_schema(schema_generator=_NothingRequired)
