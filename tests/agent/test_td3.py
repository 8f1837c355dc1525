"""TD3 agent core: config, networks and the update, checked against hand computations."""

from __future__ import annotations

import copy
import dataclasses
import json
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from twinnav.agent.config import ConfigError, TD3Config
from twinnav.agent.networks import Actor, ConcatCritic, SplitCritic, TwinCritic
from twinnav.agent.td3 import TD3

OBS, ACT = 4, 2
TINY = TD3Config(hidden=(3, 2), policy_noise=0.0)


def make_batch(rng: np.random.Generator, n: int = 8, obs_dim: int = OBS, act_dim: int = ACT, **kw):
    """A batch shaped like twinnav.agent.buffers.Batch (duck-typed)."""
    fields = dict(
        obs=rng.standard_normal((n, obs_dim), dtype=np.float32),
        action=rng.uniform(-1, 1, (n, act_dim)).astype(np.float32),
        reward=rng.standard_normal(n).astype(np.float32),
        next_obs=rng.standard_normal((n, obs_dim), dtype=np.float32),
        done=(rng.random(n) < 0.25).astype(np.float32),
        weights=np.ones(n, np.float32),
        indices=np.arange(n, dtype=np.int64),
        is_demo=np.zeros(n, bool),
        from_priority=np.zeros(n, bool),
    )
    fields.update(kw)
    return SimpleNamespace(**fields)


def params(module: torch.nn.Module) -> dict[str, np.ndarray]:
    return {k: v.detach().numpy().astype(np.float64) for k, v in module.state_dict().items()}


def moved(before: list[torch.Tensor], module: torch.nn.Module) -> bool:
    """True if any parameter of ``module`` differs from its copy in ``before``."""
    return any(not torch.equal(p, q) for p, q in zip(module.parameters(), before, strict=True))


def relu(x):
    return np.maximum(x, 0.0)


def np_actor(p, s):
    h = relu(s @ p["l1.weight"].T + p["l1.bias"])
    h = relu(h @ p["l2.weight"].T + p["l2.bias"])
    return np.tanh(h @ p["l3.weight"].T + p["l3.bias"])


def np_split_critic(p, s, a):
    s1 = relu(s @ p["l1.weight"].T + p["l1.bias"])
    h = relu(s1 @ p["l2_s.weight"].T + a @ p["l2_a.weight"].T + p["l2_s.bias"])
    return (h @ p["l3.weight"].T + p["l3.bias"])[:, 0]


def sub(p: dict, prefix: str) -> dict:
    return {k.removeprefix(prefix): v for k, v in p.items() if k.startswith(prefix)}


# --- config -------------------------------------------------------------------------------------


def test_config_defaults_are_table_one():
    c = TD3Config()
    assert (c.max_steps, c.expl_noise_start, c.expl_noise_end, c.expl_decay_steps) == (
        500,
        1.0,
        0.1,
        500_000,
    )
    assert (c.batch_size, c.discount, c.tau) == (40, 0.99999, 0.005)
    assert (c.policy_noise, c.noise_clip, c.policy_delay) == (0.2, 0.5, 2)
    assert (c.replay_size, c.priority_size, c.priority_alpha) == (1_000_000, 1_000_000, 0.6)
    assert (c.actor_lr, c.critic_lr, c.hidden, c.critic) == (1e-3, 1e-3, (800, 600), "split")
    assert (c.priority_fraction, c.device, c.torch_threads, c.bc_weight_start) == (
        0.5,
        "cpu",
        None,
        0.0,
    )


def test_config_round_trips_through_json():
    c = TD3Config(hidden=(64, 32), critic="concat", torch_threads=2, seed=7, discount=0.99)
    back = TD3Config.from_dict(json.loads(json.dumps(c.to_dict())))
    assert back == c and back.hidden == (64, 32)
    assert TD3Config.from_dict({}) == TD3Config()
    assert TD3Config.from_dict({"tau": 1}).tau == 1.0  # an int where a float goes is fine


@pytest.mark.parametrize(
    ("data", "key", "problem"),
    [
        ({"batchsize": 40}, "batchsize", "unknown key"),
        ({"batch_size": "40"}, "batch_size", "expected an integer"),
        ({"batch_size": 40.0}, "batch_size", "expected an integer"),
        ({"policy_delay": True}, "policy_delay", "expected an integer"),
        ({"tau": "0.005"}, "tau", "expected a number"),
        ({"discount": float("nan")}, "discount", "finite"),
        ({"discount": 1.5}, "discount", "[0, 1]"),
        ({"tau": 0.0}, "tau", "(0, 1]"),
        ({"batch_size": 0}, "batch_size", ">= 1"),
        ({"actor_lr": -1e-3}, "actor_lr", "> 0"),
        ({"priority_alpha": 2.0}, "priority_alpha", "[0, 1]"),
        ({"hidden": [800]}, "hidden", "pair of integers"),
        ({"hidden": [0, 600]}, "hidden", ">= 1"),
        ({"critic": "deep"}, "critic", "'split' or 'concat'"),
        ({"device": "toaster"}, "device", "torch device"),
        ({"torch_threads": 0}, "torch_threads", ">= 1"),
        ({"bc_decay_updates": 0}, "bc_decay_updates", ">= 1"),
    ],
)
def test_config_errors_name_key_and_problem(data, key, problem):
    with pytest.raises(ConfigError) as info:
        TD3Config.from_dict(data)
    message = str(info.value)
    assert f"TD3Config.{key}:" in message and problem in message
    assert isinstance(info.value, ValueError)


def test_config_is_validated_on_construction_and_immutable():
    with pytest.raises(ConfigError, match="noise_clip"):
        TD3Config(noise_clip=-0.1)
    with pytest.raises(ConfigError, match="expected a dict"):
        TD3Config.from_dict([("tau", 0.1)])
    c = TD3Config()
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.tau = 0.1  # type: ignore[misc]


def test_exploration_sigma_decays_linearly_then_stays():
    c = TD3Config()
    assert c.exploration_sigma(0) == 1.0
    assert c.exploration_sigma(-5) == 1.0
    assert c.exploration_sigma(250_000) == pytest.approx(0.55)
    assert c.exploration_sigma(500_000) == pytest.approx(0.1)
    assert c.exploration_sigma(10**9) == pytest.approx(0.1)
    assert TD3Config(expl_decay_steps=0).exploration_sigma(0) == pytest.approx(0.1)


# --- networks -----------------------------------------------------------------------------------


def test_split_critic_is_the_documented_form_and_every_layer_learns():
    torch.manual_seed(0)
    critic = SplitCritic(OBS, ACT, (5, 3))
    s, a = torch.randn(6, OBS), torch.rand(6, ACT) * 2 - 1
    q = critic(s, a)
    assert q.shape == (6,)
    p = params(critic)
    np.testing.assert_allclose(
        q.detach().numpy(), np_split_critic(p, s.double().numpy(), a.double().numpy()), atol=1e-6
    )
    q.sum().backward()
    for name, w in critic.named_parameters():
        assert w.grad is not None and w.grad.abs().sum() > 0, f"{name} gets no gradient"


def test_actor_concat_and_twin_shapes():
    torch.manual_seed(0)
    actor = Actor(OBS, ACT, (5, 3))
    s = torch.randn(7, OBS) * 10
    a = actor(s)
    assert a.shape == (7, ACT) and a.abs().max() <= 1
    want = np_actor(params(actor), s.double().numpy())
    np.testing.assert_allclose(a.detach().numpy(), want, atol=1e-6)
    assert ConcatCritic(OBS, ACT, (5, 3))(s, a).shape == (7,)
    twin = TwinCritic(OBS, ACT, (5, 3), kind="concat")
    q1, q2 = twin(s, a)
    assert q1.shape == q2.shape == (7,) and not torch.equal(q1, q2)
    assert torch.equal(twin.q1_only(s, a), q1)


# --- TD3: target --------------------------------------------------------------------------------


def test_td_target_matches_hand_computation():
    agent = TD3(OBS, ACT, TINY)
    rng = np.random.default_rng(0)
    b = make_batch(rng, 16, done=np.array([1.0, 0.0] * 8, np.float32))
    pa, pc = params(agent.actor_target), params(agent.critic_target)
    s2 = b.next_obs.astype(np.float64)
    a2 = np.clip(np_actor(pa, s2), -1, 1)  # policy_noise=0: no smoothing noise
    q1 = np_split_critic(sub(pc, "q1."), s2, a2)
    q2 = np_split_critic(sub(pc, "q2."), s2, a2)
    want = b.reward + 0.99999 * (1 - b.done) * np.where(q1 < q2, q1, q2)
    got = agent.td_target(torch.tensor(b.reward), torch.tensor(b.next_obs), torch.tensor(b.done))
    np.testing.assert_allclose(got.numpy(), want, atol=1e-6)
    np.testing.assert_array_equal(got.numpy()[::2], b.reward[::2])  # terminal rows: y = r


def test_td_target_takes_the_smaller_critic():
    agent = TD3(OBS, ACT, dataclasses.replace(TINY, discount=0.5))
    r, s2, d = torch.tensor([1.0, 1.0]), torch.zeros(2, OBS), torch.zeros(2)
    with torch.no_grad():
        for critic, value in ((agent.critic_target.q1, 3.0), (agent.critic_target.q2, -2.0)):
            critic.l3.weight.zero_()
            critic.l3.bias.fill_(value)
    np.testing.assert_allclose(agent.td_target(r, s2, d).numpy(), [1 - 1.0, 1 - 1.0])
    with torch.no_grad():
        agent.critic_target.q1.l3.bias.fill_(-4.0)
    np.testing.assert_allclose(agent.td_target(r, s2, d).numpy(), [1 - 2.0, 1 - 2.0])


def test_target_smoothing_noise_is_clipped_and_action_too():
    agent = TD3(OBS, ACT, dataclasses.replace(TINY, policy_noise=1e3, noise_clip=0.5))
    with torch.no_grad():  # the target actor outputs exactly tanh(atanh(0.8)) = 0.8
        agent.actor_target.l3.weight.zero_()
        agent.actor_target.l3.bias.fill_(float(np.arctanh(0.8)))
    a = agent.target_action(torch.zeros(4000, OBS)).numpy()
    assert a.min() >= 0.3 - 1e-6 and a.max() <= 1.0  # 0.8 - 0.5 .. clip(0.8 + 0.5) = 1
    at_low = np.isclose(a, 0.3, atol=1e-6).mean()
    at_high = (a == 1.0).mean()
    assert at_low > 0.45 and at_high > 0.45 and at_low + at_high > 0.99

    small = TD3(OBS, ACT, dataclasses.replace(TINY, policy_noise=0.2, noise_clip=0.05))
    with torch.no_grad():
        small.actor_target.l3.weight.zero_()
        small.actor_target.l3.bias.zero_()
    a = small.target_action(torch.zeros(4000, OBS)).numpy()
    assert np.abs(a).max() <= 0.05 + 1e-7 and a.std() > 0.02


# --- TD3: the update ----------------------------------------------------------------------------


def test_critic_step_is_adam_on_the_hand_computed_loss_gradient():
    """Adam's first step moves each weight by lr * g / (|g| + eps): the sign of our gradient."""
    cfg = dataclasses.replace(TINY, critic_lr=1e-3)
    agent = TD3(OBS, ACT, cfg)
    b = make_batch(np.random.default_rng(1), 12)
    w = np.random.default_rng(2).uniform(0.2, 2.0, 12)
    b.weights = w.astype(np.float32)
    y = agent.td_target(torch.tensor(b.reward), torch.tensor(b.next_obs), torch.tensor(b.done))
    y = y.numpy().astype(np.float64)
    s, a = b.obs.astype(np.float64), b.action.astype(np.float64)
    before = params(agent.critic)

    def loss(p):
        e1 = np_split_critic(sub(p, "q1."), s, a) - y
        e2 = np_split_critic(sub(p, "q2."), s, a) - y
        return np.mean(w * (e1**2 + e2**2))

    grads = {}
    for name, value in before.items():  # central finite differences, float64
        g = np.zeros_like(value)
        for i in np.ndindex(value.shape):
            plus, minus = dict(before), dict(before)
            plus[name] = value.copy()
            plus[name][i] += 1e-6
            minus[name] = value.copy()
            minus[name][i] -= 1e-6
            g[i] = (loss(plus) - loss(minus)) / 2e-6
        grads[name] = g

    out = agent.update(b)
    assert out["losses/critic"] == pytest.approx(loss(before), rel=1e-5)
    e1 = np_split_critic(sub(before, "q1."), s, a) - y
    e2 = np_split_critic(sub(before, "q2."), s, a) - y
    np.testing.assert_allclose(out["td_errors"], np.maximum(abs(e1), abs(e2)), atol=1e-5)
    after = params(agent.critic)
    for name, g in grads.items():
        step = after[name] - before[name]
        clear = np.abs(g) > 1e-5
        np.testing.assert_allclose(step[clear], -1e-3 * np.sign(g[clear]), atol=3e-6, err_msg=name)


def test_every_critic_weight_tensor_changes_in_one_update():
    agent = TD3(OBS, ACT, TD3Config(hidden=(32, 16)))
    before = {k: v.clone() for k, v in agent.critic.state_dict().items()}
    agent.update(make_batch(np.random.default_rng(3), 40))
    for name, value in agent.critic.state_dict().items():
        changed = (value != before[name]).float().mean().item()
        assert changed > 0.8, f"critic {name}: only {changed:.0%} of its weights moved"


def test_importance_weights_scale_the_loss_and_zero_weights_freeze_the_critic():
    rng = np.random.default_rng(4)
    b = make_batch(rng, 10)
    w = rng.uniform(0, 3, 10).astype(np.float32)
    plain, weighted, frozen = (TD3(OBS, ACT, TINY) for _ in range(3))
    with torch.no_grad():
        q1, q2 = plain.critic(torch.tensor(b.obs), torch.tensor(b.action))
        y = plain.td_target(torch.tensor(b.reward), torch.tensor(b.next_obs), torch.tensor(b.done))
    per_row = ((q1 - y) ** 2 + (q2 - y) ** 2).numpy()

    no_weights = SimpleNamespace(**{k: v for k, v in vars(b).items() if k != "weights"})
    assert plain.update(no_weights)["losses/critic"] == pytest.approx(per_row.mean(), rel=1e-6)
    b.weights = w
    assert weighted.update(b)["losses/critic"] == pytest.approx((w * per_row).mean(), rel=1e-6)

    before = {k: v.clone() for k, v in frozen.critic.state_dict().items()}
    b.weights = np.zeros(10, np.float32)
    out = frozen.update(b)
    assert out["losses/critic"] == 0.0 and out["td_errors"].max() > 0  # TD errors stay unweighted
    for name, value in frozen.critic.state_dict().items():
        assert torch.equal(value, before[name]), name


def test_actor_and_targets_move_only_every_policy_delay_updates():
    agent = TD3(OBS, ACT, dataclasses.replace(TINY, policy_delay=3))
    rng = np.random.default_rng(5)
    actor_moved, target_moved, critic_moved, logged = [], [], [], []
    for _ in range(7):
        a0 = [p.clone() for p in agent.actor.parameters()]
        t0 = [p.clone() for p in agent.critic_target.parameters()]
        c0 = [p.clone() for p in agent.critic.parameters()]
        out = agent.update(make_batch(rng))
        actor_moved.append(moved(a0, agent.actor))
        target_moved.append(moved(t0, agent.critic_target))
        critic_moved.append(moved(c0, agent.critic))
        logged.append("losses/actor" in out)
    expected = [False, False, True, False, False, True, False]
    assert actor_moved == target_moved == logged == expected
    assert all(critic_moved)
    assert (agent.updates, agent.actor_updates) == (7, 2)


def test_soft_update_is_lerp_towards_the_updated_online_networks():
    tau = 0.3
    agent = TD3(OBS, ACT, dataclasses.replace(TINY, policy_delay=1, tau=tau))
    agent.update(make_batch(np.random.default_rng(6)))  # make online and target differ
    old = {
        "actor": {k: v.clone() for k, v in agent.actor_target.state_dict().items()},
        "critic": {k: v.clone() for k, v in agent.critic_target.state_dict().items()},
    }
    agent.update(make_batch(np.random.default_rng(7)))
    for kind, online, target in (
        ("actor", agent.actor, agent.actor_target),
        ("critic", agent.critic, agent.critic_target),
    ):
        for name, value in online.state_dict().items():
            want = old[kind][name] + tau * (value - old[kind][name])
            torch.testing.assert_close(target.state_dict()[name], want, rtol=0, atol=1e-6)


def test_behaviour_cloning_term_on_demo_rows_and_its_decay():
    cfg = dataclasses.replace(
        TINY, policy_delay=1, bc_weight_start=2.0, bc_decay_updates=10, bc_q_filter=False
    )
    agent = TD3(OBS, ACT, cfg)
    rng = np.random.default_rng(8)
    demo = np.array([True, False, True, False, False, False, False, False])
    b = make_batch(rng, 8, is_demo=demo)
    with torch.no_grad():
        pi = agent.actor(torch.tensor(b.obs)).numpy()
    want = ((pi - b.action) ** 2).sum(axis=1)[demo].mean()
    out = agent.update(b)
    assert out["charts/bc_weight"] == 2.0 * (1 - 1 / 10)  # weight at the actor step (update 1)
    assert out["losses/bc"] == pytest.approx(want, rel=1e-5)

    weights = [agent.update(b)["charts/bc_weight"] for _ in range(11)]
    np.testing.assert_allclose(weights[:9], 2.0 * (1 - np.arange(2, 11) / 10), atol=1e-12)
    assert weights[-1] == 0.0 and "losses/bc" not in agent.update(b)

    agent.start_bc_schedule(weight=1.0, decay_updates=4)  # human retraining restarts it
    assert agent.bc_weight() == 1.0 and "losses/bc" in agent.update(b)
    assert agent.bc_weight() == pytest.approx(1.0 - 1 / 4)
    with pytest.raises(ValueError):
        agent.start_bc_schedule(weight=-1.0)
    with pytest.raises(ValueError):
        agent.start_bc_schedule(weight=1.0, decay_updates=0)


def test_q_filter_clones_only_demo_rows_the_critic_rates_above_the_policy():
    cfg = dataclasses.replace(TINY, policy_delay=1, bc_weight_start=1.0, bc_q_filter=True)
    agent = TD3(OBS, ACT, cfg)
    rng = np.random.default_rng(10)
    demo = np.zeros(64, bool)
    demo[::2] = True
    b = make_batch(rng, 64, is_demo=demo)
    actor_before = copy.deepcopy(agent.actor)
    out = agent.update(b)
    # the actor step reads the critic as the critic step left it, and the actor from before
    with torch.no_grad():
        obs, act = torch.tensor(b.obs), torch.tensor(b.action)
        better = agent.critic.q1_only(obs, act) > agent.critic.q1_only(obs, actor_before(obs))
        pi = actor_before(obs).numpy()
    kept = demo & better.numpy()
    assert 0 < kept.sum() < demo.sum()  # the filter really drops some demo rows here
    assert out["charts/bc_rows"] == kept.sum()
    want = ((pi - b.action) ** 2).sum(axis=1)[kept].mean()
    assert out["losses/bc"] == pytest.approx(want, rel=1e-5)


def test_a_schedule_may_switch_the_q_filter_and_a_state_dict_keeps_it():
    cfg = dataclasses.replace(TINY, policy_delay=1, bc_weight_start=1.0, bc_q_filter=True)
    agent = TD3(OBS, ACT, cfg)
    demo = np.zeros(64, bool)
    demo[::2] = True
    b = make_batch(np.random.default_rng(10), 64, is_demo=demo)
    agent.start_bc_schedule(1.0, 100, q_filter=False)  # as a human-assisted retraining does
    out = agent.update(b)
    assert out["charts/bc_rows"] == demo.sum()  # every demo row cloned: no filter
    other = TD3(OBS, ACT, cfg)
    assert other.bc_q_filter
    other.load_state_dict(agent.state_dict())
    assert not other.bc_q_filter
    agent.start_bc_schedule()  # back to the config's
    assert agent.bc_q_filter


def test_behaviour_cloning_changes_the_actor_step_only_with_demo_rows():
    cfg = dataclasses.replace(TINY, policy_delay=1)
    b = make_batch(np.random.default_rng(9), 8)
    runs = {}
    for name, bc, is_demo in (
        ("off", 0.0, np.ones(8, bool)),
        ("no_demo", 5.0, np.zeros(8, bool)),
        ("on", 5.0, np.ones(8, bool)),
    ):
        agent = TD3(OBS, ACT, dataclasses.replace(cfg, bc_weight_start=bc))
        b.is_demo = is_demo
        agent.update(b)
        runs[name] = agent.actor
    assert not moved(list(runs["off"].parameters()), runs["no_demo"])
    assert moved(list(runs["off"].parameters()), runs["on"])


def test_same_seed_same_run_bit_for_bit_and_other_seed_differs():
    cfg = TD3Config(hidden=(16, 8))  # with smoothing noise: the agent's own generator
    a, b = TD3(OBS, ACT, cfg), TD3(OBS, ACT, cfg)
    c = TD3(OBS, ACT, dataclasses.replace(cfg, seed=1))
    torch.manual_seed(123)  # global torch state must not matter
    outs_a = [a.update(make_batch(np.random.default_rng(i))) for i in range(4)]
    torch.manual_seed(999)
    outs_b = [b.update(make_batch(np.random.default_rng(i))) for i in range(4)]
    for x, y in zip(outs_a, outs_b, strict=True):
        assert {k: v for k, v in x.items() if k != "td_errors"} == {
            k: v for k, v in y.items() if k != "td_errors"
        }
        np.testing.assert_array_equal(x["td_errors"], y["td_errors"])
    assert not moved(list(a.critic.parameters()), b.critic)
    assert not torch.equal(a.actor_target.l1.weight, c.actor_target.l1.weight)


def test_state_dict_round_trip_gives_the_identical_next_update():
    cfg = TD3Config(hidden=(16, 8))
    a = TD3(OBS, ACT, cfg)
    for i in range(3):
        a.update(make_batch(np.random.default_rng(i)))
    b = TD3(OBS, ACT, dataclasses.replace(cfg, seed=5))
    b.load_state_dict(a.state_dict())
    batch = make_batch(np.random.default_rng(10))
    out_a, out_b = a.update(batch), b.update(batch)
    assert out_a["losses/critic"] == out_b["losses/critic"]
    assert out_a["losses/actor"] == out_b["losses/actor"]
    assert not moved(list(a.actor.parameters()), b.actor)


def test_act_single_and_batched_clipped_float32_and_seeded_noise():
    agent = TD3(OBS, ACT, TD3Config(hidden=(16, 8)))
    obs = np.random.default_rng(0).standard_normal((5, OBS)).astype(np.float32) * 50
    batched = agent.act(obs)
    single = agent.act(obs[0])
    assert batched.shape == (5, ACT) and single.shape == (ACT,) and single.dtype == np.float32
    np.testing.assert_allclose(single, batched[0], atol=1e-6)
    noisy = agent.act(obs, noise_sigma=5.0, rng=np.random.default_rng(1))
    assert np.abs(noisy).max() <= 1.0 and (np.abs(noisy) == 1.0).any()
    np.testing.assert_array_equal(noisy, agent.act(obs, 5.0, np.random.default_rng(1)))
    read_only = obs.copy()
    read_only.flags.writeable = False
    np.testing.assert_array_equal(agent.act(read_only), batched)
    agent.act(obs[0].astype(np.float64).tolist())  # lists and float64 are accepted


def test_update_rejects_misshapen_columns_and_runs_concat_critic():
    agent = TD3(OBS, ACT, dataclasses.replace(TINY, critic="concat"))
    b = make_batch(np.random.default_rng(11))
    out = agent.update(b)
    assert out["td_errors"].shape == (8,) and np.isfinite(out["losses/critic"])
    for key in ("values/q1_mean", "values/q2_mean", "values/target_mean", "td/abs_mean"):
        assert key in out
    b.reward = np.zeros(9, np.float32)
    with pytest.raises(ValueError, match="reward"):
        agent.update(b)


CONFIG_CASES = {
    "cuda absent": ({"device": "cuda"}, "TD3Config.device"),
    "cuda index absent": ({"device": "cuda:97"}, "TD3Config.device"),
    "meta device": ({"device": "meta"}, "TD3Config.device"),
    "huge replay": ({"replay_size": 10**12}, "TD3Config.replay_size"),
    "replay as 1e12": ({"replay_size": 1e12}, "TD3Config.replay_size"),
    "huge network": ({"hidden": [200000, 200000]}, "TD3Config.hidden"),
    "huge torch_threads": ({"torch_threads": 10**9}, "TD3Config.torch_threads"),
    "nan lr": ({"actor_lr": float("nan")}, "TD3Config.actor_lr"),
    "inf tau": ({"tau": float("inf")}, "TD3Config.tau"),
    "nan width": ({"hidden": [float("nan"), 4]}, "TD3Config.hidden"),
    "inf seed": ({"seed": float("inf")}, "TD3Config.seed"),
}


@pytest.mark.parametrize("case", sorted(CONFIG_CASES))
def test_a_config_this_machine_cannot_run_is_one_line_naming_the_key(tmp_path, capsys, case):
    from twinnav.cli import main

    data, key = CONFIG_CASES[case]
    if data.get("device", "").startswith("cuda") and torch.cuda.device_count() > 97:
        pytest.skip("this machine has the device")
    if case == "cuda absent" and torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    path = tmp_path / "cfg.json"
    path.write_text(json.dumps(data))  # NaN and Infinity as Python's json writes them
    rc = main(["train", "--out", str(tmp_path / "r"), "--config", str(path), "--episodes", "1"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert key in err
    assert not (tmp_path / "r").exists()


def test_memory_refusals_say_how_much_it_would_take():
    from twinnav.agent.config import check_fits_machine, machine_memory_bytes

    if not machine_memory_bytes():
        pytest.skip("the platform does not report its memory")
    with pytest.raises(ConfigError, match=r"need .*TiB when full.*of this machine's"):
        check_fits_machine(TD3Config(replay_size=10**12), 24, 2, buffers=True)
    with pytest.raises(ConfigError, match=r"needs [0-9.,]+ [GT]iB for the networks"):
        TD3(24, 2, TD3Config(hidden=(200_000, 200_000)))
    check_fits_machine(TD3Config(), 24, 2, buffers=True)  # the paper's sizes fit
