"""Imitation warm start of a PPO agent (``[train] warm_start``): DAgger from a full-state teacher.

PPO from scratch stays far from the tuned clipped-optimal LQR on its own reward
(docs/results.md). A warm start gives PPO that law as its starting point:

1. **DAgger** (Ross, Gordon & Bagnell 2011) over ``rounds`` rounds. In round ``k`` each env acts
   with the teacher with probability ``0.5**k`` per decision and with the student (the PPO
   actor's most likely level) otherwise; every visited state is labelled with the level nearest
   to the teacher's current (:meth:`mrd._core.EnvBatch.teacher_levels`: the teacher sees the
   whole plant state, the student only its observation). After each round the actor is fitted
   to all labels so far by cross-entropy. With ``departure_weight`` w > 1 (``[train]
   warm_start_departure_weight``), a label where ``lqr-rollout`` departs from its base law's
   level weighs w times as much as one where it keeps it: the rollout departs only where
   two sets of road futures agree that it pays, so it keeps its base law's level at many states
   where departing would pay too, and a student that follows the most frequent label there
   departs still less often (docs/results.md, nineteenth round).
2. **Critic fit**: the student then drives the envs, and the value network is fitted to the
   discounted returns of the states that have at least :data:`RETURN_HORIZON` decisions of
   their episode after them (so the truncated tail weighs ``gamma**RETURN_HORIZON`` at most).
3. PPO then trains as usual from these networks.

The teacher law acts through the MR damper, with the config's ``[control]`` gains or, with
``tune``, the gains :func:`mrd.tuning.tune_baselines` finds best for the run's own reward (road
seeds 101-102 of C and D, disjoint from every evaluation seed): the strongest causal law at
the agent's objective is where PPO starts. ``lqr-rollout`` (the clipped LQR improved by one
step of stochastic rollout, :func:`mrd.simulate.rollout_law`) is tuned through its base law's
gains, and costs thousands of simulated periods per label (the envs are split over the
batch's threads). Every
decision of the warm start is counted in ``warm_start.json`` next to the run, so budgets stay
comparable. Everything is seeded by ``[train] seed``: the same seed gives the same networks.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from mrd.config import Config, ConfigError

#: Decisions of its episode a state must have after it for its discounted return to be a value
#: target (gamma = 0.99: the unseen tail weighs at most 0.99**500 = 0.7 %).
RETURN_HORIZON = 500
#: Minibatch size and Adam learning rate of the actor and critic fits.
FIT_BATCH = 1024
FIT_LEARNING_RATE = 1e-3


@dataclass
class WarmStartReport:
    """What a warm start did (written to ``warm_start.json``)."""

    teacher: str
    #: The teacher's ``[control]`` gains.
    teacher_gains: dict[str, float] = field(default_factory=dict)
    decisions: int = 0
    #: Per DAgger round: labels so far, and the fraction the actor reproduces after its fit.
    rounds: list[dict[str, float]] = field(default_factory=list)
    #: Share of the DAgger labels where the teacher departs from its base law's level (None for a
    #: teacher without one), and the weight each such label had in the actor's fit.
    departure_share: float | None = None
    departure_weight: float = 1.0
    #: Temperature of the cost-weighted labels (None: the teacher's levels, by cross-entropy).
    cost_temperature: float | None = None
    #: Independent draws of the teacher's road futures behind each label (:func:`draws_labels`).
    teacher_draws: int = 1
    #: Student's agreement with the teacher on the critic's rollout (states it visits itself; every
    #: decision, or every :data:`AGREEMENT_STRIDE`-th one).
    student_agreement: float = 0.0
    critic_targets: int = 0
    #: RMS error of the fitted critic on its targets (None when there were none).
    critic_rmse: float | None = None

    def as_dict(self) -> dict[str, Any]:
        return {
            "teacher": self.teacher,
            "teacher_gains": self.teacher_gains,
            "decisions": self.decisions,
            "rounds": self.rounds,
            "departure_share": self.departure_share,
            "departure_weight": self.departure_weight,
            "cost_temperature": self.cost_temperature,
            "teacher_draws": self.teacher_draws,
            "student_agreement": self.student_agreement,
            "critic_targets": self.critic_targets,
            "critic_rmse": self.critic_rmse,
        }


def _actor_logits(policy: Any, obs: Any) -> Any:
    features = policy.extract_features(obs, policy.pi_features_extractor)
    return policy.action_net(policy.mlp_extractor.forward_actor(features))


def _values(policy: Any, obs: Any) -> Any:
    features = policy.extract_features(obs, policy.vf_features_extractor)
    return policy.value_net(policy.mlp_extractor.forward_critic(features)).squeeze(-1)


def _student_levels(policy: Any, obs: npt.NDArray[np.float32]) -> npt.NDArray[np.int64]:
    import torch

    with torch.no_grad():
        logits = _actor_logits(policy, torch.as_tensor(obs))
    out: npt.NDArray[np.int64] = logits.argmax(dim=1).numpy().astype(np.int64)
    return out


def _fit(
    params: list[Any],
    loss_of: Any,
    n: int,
    epochs: int,
    rng: np.random.Generator,
) -> None:
    import torch

    opt = torch.optim.Adam(params, lr=FIT_LEARNING_RATE)
    for _ in range(epochs):
        order = rng.permutation(n)
        for start in range(0, n, FIT_BATCH):
            idx = torch.as_tensor(order[start : start + FIT_BATCH])
            opt.zero_grad()
            loss = loss_of(idx)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(params, 1.0)
            opt.step()


#: Every how many decisions of the critic's rollout the student's agreement with a teacher is
#: measured (every one by default): ``lqr-rollout`` costs thousands of simulated periods a label.
AGREEMENT_STRIDE = {"lqr-rollout": 10}
#: The teachers with a base law, each with the ``[control]`` key that names it: the base law's
#: gains are what ``tune`` tunes for a teacher too slow to tune itself, and its level at a
#: state is what the teacher's departing labels differ from (``departure_weight``).
BASE_LAW_KEY = {"lqr-rollout": "rollout_base_law"}


def base_law_of(teacher: str, config: Config) -> str | None:
    """``teacher``'s base law under ``config`` (``lqr-rollout``: ``[control] rollout_base_law``,
    ``lqr-clipped`` by default), None for a teacher without one."""
    key = BASE_LAW_KEY.get(teacher)
    return None if key is None else str(config["control"][key])


def tuned_laws(law: str) -> tuple[str, ...]:
    """The laws :func:`mrd.tuning.tune_baselines` tunes to tune ``law``: ``linear-clipped``'s
    search starts from the tuned ``lqr-clipped`` point, whose weights are also the cost of a
    rollout on it."""
    return ("lqr-clipped", law) if law == "linear-clipped" else (law,)


#: Teachers that estimate every level's cost (:meth:`mrd._core.EnvBatch.teacher_costs`).
COST_TEACHERS = ("lqr-rollout",)
#: What a warm start's labels can be (``[train] warm_start_labels``): the teacher's levels, or
#: every level's cost (a teacher of :data:`COST_TEACHERS`).
WARM_START_LABELS = ("levels", "costs")
#: Teachers whose choice depends on the road futures they draw (``[control] rollout_seed``), so
#: that a label can average several draws (``[train] warm_start_teacher_draws``).
DRAW_TEACHERS = ("lqr-rollout",)
#: Most draws a label may average (each costs a whole teacher's work).
MAX_TEACHER_DRAWS = 16


def draws_labels(batch: Any, teacher: str, config: Config, draws: int) -> npt.NDArray[np.int64]:
    """The label of every env of ``batch`` (an :class:`mrd._core.EnvBatch` whose teachers have
    ``config``'s gains) from ``draws`` independent draws of the teacher's road futures: the
    teacher is asked with ``[control] rollout_seed`` = the config's + 0, 1, ..., ``draws`` - 1,
    and the label is the level nearest to the mean of the currents it picks (the lower of two
    equally near). One draw is the teacher's own level. The teacher picks by a few sampled
    futures, so at one state another draw often picks another level (docs/results.md,
    twenty-third round); the mean of several draws is a steadier function of the state, which a
    student can fit. Leaves the teachers at ``config``."""
    if draws == 1:
        labels: npt.NDArray[np.int64] = batch.teacher_levels(teacher)
        return labels
    table = np.asarray(config["env"]["current_levels_a"], dtype=np.float64)
    seed = int(config["control"]["rollout_seed"])
    picks = []
    try:
        for k in range(draws):
            drawn = copy.deepcopy(config)
            drawn["control"]["rollout_seed"] = seed + k
            batch.set_teachers(drawn)
            picks.append(table[batch.teacher_levels(teacher)])
    finally:
        batch.set_teachers(config)
    mean_a = np.mean(picks, axis=0)
    out: npt.NDArray[np.int64] = np.abs(mean_a[:, None] - table[None, :]).argmin(axis=1).astype(np.int64)
    return out


def check_teacher_draws(draws: Any, teacher: str, labels: str) -> None:
    """Raises :class:`ConfigError` unless ``draws`` is a whole number of draws a label of
    ``teacher``'s ``labels`` can average (``[train] warm_start_teacher_draws``)."""
    name = "[train] warm_start_teacher_draws"
    if isinstance(draws, bool) or not isinstance(draws, int) or not 1 <= draws <= MAX_TEACHER_DRAWS:
        raise ConfigError(f"{name}: expected an integer in [1, {MAX_TEACHER_DRAWS}], got {draws!r}")
    if draws > 1 and teacher not in DRAW_TEACHERS:
        raise ConfigError(
            f"{name} = {draws}: only {DRAW_TEACHERS} draw road futures, not warm_start = {teacher!r} (use 1)"
        )
    if draws > 1 and labels != "levels":
        raise ConfigError(
            f'{name} = {draws}: averages level labels; warm_start_labels = "{labels}" already averages '
            "its screen's and second look's futures (use 1)"
        )


def soft_cost_targets(costs: npt.NDArray[np.float64], temperature: float) -> npt.NDArray[np.float32]:
    """Per row of ``costs`` (states x levels), the distribution ``softmax(-regret / temperature)``
    over the levels, where a level's regret is its cost above the row's least, divided by that
    least: a level within ``temperature`` of the cheapest keeps a share of the label, and a
    costlier one (or a diverged one, cost infinity) next to none. A row without a finite cost
    is given to its first level (such a state cannot be labelled; none was seen)."""
    least = costs.min(axis=1, keepdims=True)
    finite = np.isfinite(least[:, 0])
    usable = finite[:, None] & np.isfinite(costs)
    regret = np.divide(
        costs - np.where(finite, least[:, 0], 0.0)[:, None],
        np.maximum(least, 1e-300),
        where=usable,
        out=np.zeros_like(costs),
    )
    logits = np.where(usable, -regret / temperature, -np.inf)
    logits[~finite, 0] = 0.0
    logits -= logits.max(axis=1, keepdims=True)
    e = np.exp(logits)
    out: npt.NDArray[np.float32] = (e / e.sum(axis=1, keepdims=True)).astype(np.float32)
    return out


#: Road classes and seeds the teacher is tuned on (``tune``).
TUNING_ROADS = "CD"
TUNING_SEEDS = (101, 102)


def warm_start(
    model: Any,
    env: Any,
    teacher: str,
    decisions: int,
    rounds: int,
    epochs: int,
    seed: int,
    progress: bool = False,
    tune: Config | None = None,
    departure_weight: float = 1.0,
    cost_temperature: float | None = None,
    teacher_draws: int = 1,
) -> WarmStartReport:
    """DAgger from ``teacher`` then a critic fit, on ``model`` (an SB3 PPO) in ``env`` (its
    :class:`mrd.sb3.RustVecEnv`), with ``decisions`` decisions in all (half for DAgger, half
    for the critic's rollout). With ``tune`` (the run's config), the teacher's gains are first
    tuned for that config's reward. ``departure_weight`` weighs the labels where the teacher
    departs from its base law (a teacher of :data:`BASE_LAW_KEY`; the others have no such labels;
    1 weighs every label alike). With ``cost_temperature`` τ (a teacher of :data:`COST_TEACHERS`
    only), each state is labelled with the teacher's cost estimate of every level instead, and
    the actor is fitted to the soft targets ``softmax(-regret / τ)``, where a level's regret is
    its cost above the cheapest level's, relative to that cost; the DAgger rollouts act on the
    cheapest level. With ``teacher_draws`` > 1 (a teacher of :data:`DRAW_TEACHERS`, level labels
    only), each label is the mean of that many draws of the teacher's road futures
    (:func:`draws_labels`), and so is the teacher the student's agreement is measured against.
    Leaves ``env`` reset for PPO."""
    import torch
    from tqdm import tqdm

    from mrd import _core

    if teacher not in _core.teacher_names():
        raise ConfigError(f"[train] warm_start: unknown teacher {teacher!r} (use one of {_core.teacher_names()})")
    if rounds < 1 or epochs < 1:
        raise ConfigError("[train] warm_start_rounds and warm_start_epochs must be >= 1")
    if cost_temperature is not None:
        if teacher not in COST_TEACHERS:
            raise ConfigError(
                f'[train] warm_start_labels = "costs": only {COST_TEACHERS} estimate each level\'s cost, '
                f"not {teacher!r}"
            )
        if not (np.isfinite(cost_temperature) and cost_temperature > 0):
            raise ConfigError(f"[train] warm_start_cost_temperature: expected a number > 0, got {cost_temperature!r}")
    check_teacher_draws(teacher_draws, teacher, "costs" if cost_temperature is not None else "levels")
    # A teacher without a base law (the clipped LQR itself, Skyhook) never departs from one,
    # so the weight changes nothing there.
    base_law = base_law_of(teacher, env.config)
    report = WarmStartReport(
        teacher, departure_weight=departure_weight, cost_temperature=cost_temperature, teacher_draws=teacher_draws
    )
    teacher_config: Config = env.config
    if tune is not None:
        from mrd.tuning import tune_baselines

        # lqr-rollout is tuned through its base law: its own search is far too slow to sweep.
        laws = tuned_laws(base_law or teacher)
        # Only the reward's gains are used, so only the reward's gain is searched.
        tuning = tune_baselines(
            laws=laws,
            roads=TUNING_ROADS,
            seeds=TUNING_SEEDS,
            config=tune,
            progress=progress,
            search_objectives=("reward",),
        )
        teacher_config = tune
        for law in laws:
            teacher_config = tuning.config_for(law, "reward", teacher_config)
        env.batch.set_teachers(teacher_config)
        report.teacher_gains = {k: v for law in laws for k, v in tuning.best["reward"][law].items()}
    n_envs = int(env.num_envs)
    per_round = max(1, decisions // 2 // rounds // n_envs)
    critic_steps = max(RETURN_HORIZON * 2, decisions // 2 // n_envs)
    rng = np.random.default_rng(seed)
    policy = model.policy
    obs_rows: list[npt.NDArray[np.float32]] = []
    label_rows: list[npt.NDArray[np.int64]] = []
    departed_rows: list[npt.NDArray[np.bool_]] = []
    cost_rows: list[npt.NDArray[np.float64]] = []
    total = rounds * per_round + critic_steps
    bar = tqdm(total=total * n_envs, unit="step", desc=f"warm start from {teacher}", disable=not progress)
    obs = env.reset()
    policy.set_training_mode(False)
    for k in range(rounds):
        beta = 0.5**k
        for _ in range(per_round):
            if cost_temperature is None:
                labels = draws_labels(env.batch, teacher, teacher_config, teacher_draws)
            else:
                costs = env.batch.teacher_costs(teacher)
                cost_rows.append(costs)
                labels = np.argmin(costs, axis=1).astype(np.int64)
            obs_rows.append(obs.copy())
            label_rows.append(labels)
            if base_law is not None:
                departed_rows.append(labels != env.batch.teacher_levels(base_law))
            act = labels if k == 0 else np.where(rng.random(n_envs) < beta, labels, _student_levels(policy, obs))
            obs, _, _, _ = env.step(act)
            bar.update(n_envs)
        x = torch.as_tensor(np.concatenate(obs_rows))
        y = torch.as_tensor(np.concatenate(label_rows))
        departed = np.concatenate(departed_rows) if departed_rows else np.zeros(len(y), dtype=bool)
        wt = torch.as_tensor(np.where(departed, departure_weight, 1.0), dtype=torch.float32)
        policy.set_training_mode(True)
        actor_params = [
            *policy.mlp_extractor.policy_net.parameters(),
            *policy.action_net.parameters(),
        ]

        # Soft targets from the relative regrets when the label of a state is every level's cost.
        q_all = None
        if cost_temperature is not None:
            q_all = torch.as_tensor(soft_cost_targets(np.concatenate(cost_rows), cost_temperature))

        def actor_loss(idx: Any, x: Any = x, y: Any = y, wt: Any = wt, q: Any = q_all) -> Any:
            logits = _actor_logits(policy, x[idx])
            if q is not None:
                return -(q[idx] * torch.nn.functional.log_softmax(logits, dim=1)).sum(dim=1).mean()
            each = torch.nn.functional.cross_entropy(logits, y[idx], reduction="none")
            return (wt[idx] * each).sum() / wt[idx].sum()

        _fit(actor_params, actor_loss, len(y), epochs, rng)
        policy.set_training_mode(False)
        picks = _student_levels(policy, x.numpy())
        fitted = {"labels": float(len(y)), "fit_agreement": float((picks == y.numpy()).mean())}
        if cost_rows:
            # What the student's picks cost above the cheapest level, relative to it (mean).
            c = np.concatenate(cost_rows)
            least = c.min(axis=1)
            ok = np.isfinite(least) & (least > 0)
            chosen = c[np.arange(len(c)), picks]
            fitted["fit_regret"] = float(np.mean(np.minimum((chosen[ok] - least[ok]) / least[ok], 1e6)))
        report.rounds.append(fitted)
    if base_law is not None:
        report.departure_share = float(np.concatenate(departed_rows).mean())
    # The critic: the student's own rollout, discounted returns within each episode.
    gamma = float(model.gamma)
    obs_seq = np.empty((critic_steps, n_envs, obs.shape[1]), dtype=np.float32)
    rew_seq = np.empty((critic_steps, n_envs))
    done_seq = np.empty((critic_steps, n_envs), dtype=bool)
    agree_n, asked = 0, 0
    stride = AGREEMENT_STRIDE.get(teacher, 1)
    for t in range(critic_steps):
        act = _student_levels(policy, obs)
        if t % stride == 0:
            agree_n += int((act == draws_labels(env.batch, teacher, teacher_config, teacher_draws)).sum())
            asked += 1
        obs_seq[t] = obs
        obs, rew, done, _ = env.step(act)
        rew_seq[t] = rew
        done_seq[t] = done
        bar.update(n_envs)
    bar.close()
    report.student_agreement = agree_n / (asked * n_envs)
    ret = np.zeros((critic_steps, n_envs))
    left = np.zeros((critic_steps, n_envs), dtype=np.int64)  # decisions of the episode from t on
    acc = np.zeros(n_envs)
    count = np.zeros(n_envs, dtype=np.int64)
    seen_end = np.zeros(n_envs, dtype=bool)
    for t in range(critic_steps - 1, -1, -1):
        acc = np.where(done_seq[t], 0.0, acc)
        count = np.where(done_seq[t], 0, count)
        seen_end |= done_seq[t]
        acc = rew_seq[t] + gamma * acc
        count = count + 1
        ret[t] = acc
        # A state whose episode end lies beyond the window has an unknown tail: count it as
        # long-enough only by the decisions actually seen.
        left[t] = count
    usable = left >= RETURN_HORIZON
    xs = torch.as_tensor(obs_seq[usable])
    ys = torch.as_tensor(ret[usable], dtype=torch.float32)
    report.critic_targets = int(usable.sum())
    if report.critic_targets:
        policy.set_training_mode(True)
        critic_params = [*policy.mlp_extractor.value_net.parameters(), *policy.value_net.parameters()]
        _fit(
            critic_params,
            lambda idx: torch.nn.functional.mse_loss(_values(policy, xs[idx]), ys[idx]),
            len(ys),
            epochs * 4,
            rng,
        )
        policy.set_training_mode(False)
        with torch.no_grad():
            report.critic_rmse = float(torch.sqrt(torch.mean((_values(policy, xs) - ys) ** 2)))
    report.decisions = total * n_envs
    env.reset()
    return report
