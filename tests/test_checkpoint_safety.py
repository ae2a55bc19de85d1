"""User checkpoints load without running code; genuine SB3 models load and are scored."""

from __future__ import annotations

import base64
import io
import json
import os
import pickle
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
import torch  # noqa: E402
from helpers import cartpole_paper_ranking, residual_lockstep  # noqa: E402
from stable_baselines3 import PPO, SAC, TD3  # noqa: E402

import smc_gym  # noqa: E402,F401
from eval import checkpoints as C  # noqa: E402


class _Payload:
    """Unpickling this writes a marker file (what a malicious checkpoint would do)."""

    def __init__(self, marker: str) -> None:
        self.marker = marker

    def __reduce__(self):
        return (exec, (f"open({self.marker!r}, 'w').write('pwned')",))


def _evil_bytes(marker: Path) -> bytes:
    return pickle.dumps(_Payload(str(marker)))


@pytest.fixture(scope="module")
def ppo_residual(tmp_path_factory):
    """A genuine (just initialised) PPO for the cart-pole residual env, saved by SB3."""
    d = tmp_path_factory.mktemp("ckpt")
    env = gym.make("smc_gym/CartPoleResidual-v0", duration=1.0)
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=32, seed=0, device="cpu")
    path = d / "ppo_res.zip"
    model.save(path)
    return model, path


def _rezip(src: Path, dst: Path, replace: dict[str, bytes]) -> Path:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = replace.get(item.filename, zin.read(item.filename))
            zout.writestr(item.filename, data)
    return dst


def test_payload_is_real(tmp_path):
    marker = tmp_path / "proof"
    pickle.loads(_evil_bytes(marker))  # the payload does run when unpickled normally
    assert marker.exists()


def test_malicious_policy_pth_refused(tmp_path, ppo_residual):
    _, good = ppo_residual
    marker = tmp_path / "marker_pth"
    raw = _rezip(good, tmp_path / "raw.zip", {"policy.pth": _evil_bytes(marker)})
    buf = io.BytesIO()
    torch.save({"w": _Payload(str(marker))}, buf)  # torch's own zip format around the payload
    tz = _rezip(good, tmp_path / "torchfmt.zip", {"policy.pth": buf.getvalue()})
    for p in (raw, tz):
        with pytest.raises(C.UnsafeCheckpointError, match="weights_only"):
            C.read_checkpoint(p)
    assert not marker.exists()


def test_non_tensor_weights_refused(tmp_path, ppo_residual):
    _, good = ppo_residual
    buf = io.BytesIO()
    torch.save({"w": torch.zeros(2), "note": "a string"}, buf)
    p = _rezip(good, tmp_path / "nontensor.zip", {"policy.pth": buf.getvalue()})
    with pytest.raises(C.UnsafeCheckpointError, match="not a tensor"):
        C.read_checkpoint(p)
    with pytest.raises(C.UnsafeCheckpointError, match="not an SB3 checkpoint"):
        (tmp_path / "x.zip").write_bytes(b"not a zip")
        C.read_checkpoint(tmp_path / "x.zip")


def test_malicious_data_ignored_and_scored(tmp_path, ppo_residual):
    """``data``'s :serialized: fields would run code under SB3's load; here they are never read."""
    _, good = ppo_residual
    marker = tmp_path / "marker_data"
    with zipfile.ZipFile(good) as z:
        data = json.loads(z.read("data"))
    evil = base64.b64encode(_evil_bytes(marker)).decode()
    data["policy_class"] = {":type:": "<class 'abc.ABCMeta'>", ":serialized:": evil}
    data["observation_space"] = {":type:": "x", ":serialized:": evil}
    p = _rezip(good, tmp_path / "evil_data.zip", {"data": json.dumps(data).encode()})
    rank = cartpole_paper_ranking(tmp_path / "lb", f"mine={p}:smc_gym/CartPoleResidual-v0")
    assert rank["mine"]["rank"] is not None and rank["mine"]["n_errors"] == 0, rank["mine"]
    assert np.isfinite(rank["mine"]["score"])
    assert not marker.exists()
    csv = (tmp_path / "lb" / "leaderboard.csv").read_text()
    assert ",mine," in csv


def test_residual_checkpoint_matches_sb3_on_the_wrapper(ppo_residual):
    """The base-env adapter reproduces model.predict on the ResidualSMC env step for step."""
    model, path = ppo_residual
    with torch.no_grad():  # make the residual visible (the fresh action net outputs ~0)
        model.policy.action_net.weight.mul_(300.0)
    buf = Path(str(path).replace(".zip", "_big.zip"))
    model.save(buf)
    wrapped = gym.make("smc_gym/CartPoleResidual-v0", duration=0.5)
    base = gym.make("smc_gym/CartPole-v0", duration=0.5)
    spec = C.resolve_spec("smc_gym/CartPoleResidual-v0", {}, "test")
    pol = C.build_policy(C.read_checkpoint(buf), spec, base)
    diffs, residuals = residual_lockstep(model, wrapped, base, pol, seed=3)
    assert len(diffs) == 50 and max(diffs) < 1e-9
    assert max(residuals) > 0.1  # the residual really acts, so the match is not trivial


@pytest.mark.parametrize("algo", [SAC, TD3])
def test_off_policy_models_rebuild_exactly(tmp_path, algo):
    env = gym.make("smc_gym/CartPole-v0", duration=1.0)
    model = algo("MlpPolicy", env, seed=0, device="cpu", learning_starts=10**9, buffer_size=100)
    p = tmp_path / f"{algo.__name__}.zip"
    model.save(p)
    spec = C.resolve_spec("smc_gym/CartPole-v0", {}, "test")
    net = C.build_network(C.read_checkpoint(p), spec, env)
    obs = np.random.default_rng(0).normal(size=(5, 7))
    for o in obs:
        a_ref, _ = model.predict(o, deterministic=True)
        a, _ = net.predict(o, deterministic=True)
        np.testing.assert_allclose(a, a_ref, rtol=0, atol=1e-6)


def test_sidecar_and_arguments(tmp_path, ppo_residual):
    _, good = ppo_residual
    assert C.parse_policy_arg("a=/x/y.zip:smc_gym/CartPole-v0") == ("a", "/x/y.zip", "smc_gym/CartPole-v0")
    assert C.parse_policy_arg("a=/x/y.zip") == ("a", "/x/y.zip", None)
    with pytest.raises(ValueError, match="NAME=PATH"):
        C.parse_policy_arg("nothing")
    with pytest.raises(ValueError, match="cannot tell which env"):
        C.resolve_user_entry(f"a={good}")
    side = Path(str(good) + ".json")
    side.write_text(json.dumps({"env_id": "smc_gym/CartPoleResidual-v0", "agent_period": 2}))
    try:
        ue = C.resolve_user_entry(f"a={good}")
        assert ue.spec.env_id == "smc_gym/CartPole-v0" and ue.spec.residual and ue.spec.agent_period == 2
        side.write_text(json.dumps({"env_id": "smc_gym/CartPole-v0", "evil": 1}))
        with pytest.raises(ValueError, match="unknown sidecar keys"):
            C.resolve_user_entry(f"a={good}")
    finally:
        os.unlink(side)


def test_pure_rl_rescaled_and_obs_selected_like_smc_train(tmp_path):
    """smc-train's pure-RL convention: RescaleAction to [-1, 1] and an ObsSelect of entries."""
    idx = [0, 1, 4, 5]
    env = gym.wrappers.RescaleAction(gym.make("smc_gym/CartPole-v0", duration=1.0), -1.0, 1.0)
    env = gym.wrappers.TransformObservation(
        env, lambda o: o[idx], gym.spaces.Box(-np.inf, np.inf, (len(idx),), np.float64))
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=32, seed=1, device="cpu")
    with torch.no_grad():
        model.policy.action_net.weight.mul_(100.0)
    p = tmp_path / "rl.zip"
    model.save(p)
    Path(str(p) + ".json").write_text(json.dumps({"rescale_action": True, "obs_indices": idx}))
    ue = C.resolve_user_entry(f"rl={p}:smc_gym/CartPole-v0")
    base = gym.make("smc_gym/CartPole-v0", duration=1.0)
    pol = C.build_policy(C.read_checkpoint(p), ue.spec, base)
    acts = []
    for o in np.random.default_rng(1).normal(size=(6, 7)):
        a_ref, _ = model.predict(o[idx], deterministic=True)
        u_ref = -50.0 + (np.clip(a_ref, -1, 1) + 1.0) * 50.0
        pol.reset()
        u = pol.act(o)
        np.testing.assert_allclose(u, u_ref, atol=1e-5)
        acts.append(float(u[0]))
    assert np.ptp(acts) > 1.0  # the outputs really vary with the observation


# ------------------------------------------------------------------ memory limits (issue item 3)
def _members(src: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(src) as z:
        return {i.filename: z.read(i.filename) for i in z.infolist()}


def _write_zip(dst: Path, members: dict, big: dict | None = None) -> Path:
    """A zip with ``members`` and, streamed so the test never holds them, ``big`` members
    ``name -> (chunk, n_chunks)`` (deflated)."""
    with zipfile.ZipFile(dst, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as z:
        for name, data in members.items():
            z.writestr(name, data)
        for name, (chunk, n) in (big or {}).items():
            with z.open(name, "w") as fh:
                for _ in range(n):
                    fh.write(chunk)
    return dst


def _lie_about_size(p: Path, name: str, declared: int) -> None:
    """Rewrite the uncompressed size of member ``name`` in its local header and the central
    directory (the CRC and the data stay those of the real content)."""
    raw = bytearray(p.read_bytes())
    with zipfile.ZipFile(p) as z:
        info = z.getinfo(name)
    lh = info.header_offset
    assert raw[lh:lh + 4] == b"PK\x03\x04"
    raw[lh + 22:lh + 26] = declared.to_bytes(4, "little")
    i = 0
    while True:
        i = raw.index(b"PK\x01\x02", i)
        n = int.from_bytes(raw[i + 28:i + 30], "little")
        if bytes(raw[i + 46:i + 46 + n]) == name.encode():
            raw[i + 24:i + 28] = declared.to_bytes(4, "little")
            break
        i += 4
    p.write_bytes(bytes(raw))


def test_limits_are_stated():
    assert C.MAX_FILE_BYTES == 64 * 2**20 and C.MAX_WEIGHTS_BYTES == 64 * 2**20
    assert C.MAX_DATA_BYTES == 4 * 2**20 and C.MAX_SIDECAR_BYTES == 2**20 and C.MAX_JSON_DEPTH == 64


def test_huge_unused_data_member_is_not_read(tmp_path, ppo_residual):
    """A small zip whose ``data`` decompresses to 250 MB: accepted without reading ``data``
    (peak Python memory of the load stays far below it); asked for, refused at its limit."""
    import tracemalloc

    _, good = ppo_residual
    m = _members(good)
    m.pop("data")
    chunk = b'{"k": [' + b"1, " * 40000 + b'1]},'  # ~120 kB of JSON text
    p = _write_zip(tmp_path / "bigdata.zip", m, big={"data": (chunk, 250 * 2**20 // len(chunk))})
    assert p.stat().st_size < 2 * 2**20  # the file itself is small
    with zipfile.ZipFile(p) as z:
        assert z.getinfo("data").file_size >= 249 * 2**20
    tracemalloc.start()
    w = C.read_checkpoint(p)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert w["data"] == {} and w["state_dict"]
    assert peak < 16 * 2**20, peak
    with pytest.raises(C.UnsafeCheckpointError, match=f"'data'.*limit of {C.MAX_DATA_BYTES} bytes"):
        C.read_checkpoint(p, read_data=True)


def test_sparse_1gb_file_with_a_valid_zip_at_its_end_refused(tmp_path, ppo_residual):
    _, good = ppo_residual
    z = good.read_bytes()
    p = tmp_path / "sparse.zip"
    with open(p, "wb") as fh:
        fh.seek(2**30 - len(z))
        fh.write(z)
    assert p.stat().st_size == 2**30
    with zipfile.ZipFile(p) as zf:  # a valid zip (prefixed data is allowed by the format)
        assert zf.read("policy.pth") == zipfile.ZipFile(good).read("policy.pth")
    with pytest.raises(C.UnsafeCheckpointError, match=f"over the limit of {C.MAX_FILE_BYTES} bytes"):
        C.read_checkpoint(p)
    Path(str(p) + ".json").write_text(json.dumps({"env_id": "smc_gym/CartPoleResidual-v0"}))
    with pytest.raises(C.UnsafeCheckpointError, match=f"over the limit of {C.MAX_FILE_BYTES} bytes"):
        C.resolve_user_entry(f"mine={p}")  # refused on its size, before hashing or reading
    p.unlink()


def test_weights_over_the_limit_refused_declared_or_not(tmp_path, ppo_residual):
    """policy.pth decompressing past the limit: declared (size check) and hidden behind a small
    declared size (the read stops at the limit); a smaller lie is named as one."""
    _, good = ppo_residual
    m = _members(good)
    m.pop("policy.pth")
    zeros = bytes(1 << 20)
    n = C.MAX_WEIGHTS_BYTES // len(zeros) + 1
    declared = _write_zip(tmp_path / "bomb.zip", m, big={"policy.pth": (zeros, n)})
    assert declared.stat().st_size < 2 * 2**20
    with pytest.raises(C.UnsafeCheckpointError, match=f"'policy.pth' declares {n << 20} bytes, over the limit of {C.MAX_WEIGHTS_BYTES}"):
        C.read_checkpoint(declared)
    _lie_about_size(declared, "policy.pth", 1000)
    with zipfile.ZipFile(declared) as zf:
        assert zf.getinfo("policy.pth").file_size == 1000
    with pytest.raises(C.UnsafeCheckpointError, match=f"'policy.pth' decompresses to more than the limit of {C.MAX_WEIGHTS_BYTES}"):
        C.read_checkpoint(declared)
    small = _write_zip(tmp_path / "lie.zip", m, big={"policy.pth": (bytes(2000), 1)})
    _lie_about_size(small, "policy.pth", 1000)
    with pytest.raises(C.UnsafeCheckpointError, match="holds 2000 bytes but declares 1000"):
        C.read_checkpoint(small)


def test_deeply_nested_json_refused_not_recursion_error(tmp_path, ppo_residual):
    _, good = ppo_residual
    deep = b"[" * 200000 + b"]" * 200000
    p = _rezip(good, tmp_path / "deep.zip", {"data": deep})
    assert C.read_checkpoint(p)["data"] == {}  # not used, so not parsed
    with pytest.raises(C.UnsafeCheckpointError, match=f"nested deeper than the limit of {C.MAX_JSON_DEPTH}"):
        C.read_checkpoint(p, read_data=True)
    ok = _rezip(good, tmp_path / "ok.zip", {})
    side = Path(str(ok) + ".json")
    side.write_bytes(b'{"env_id": "smc_gym/CartPoleResidual-v0", "base_kwargs": ' + b'{"a": ' * 100 + b"1" + b"}" * 101)
    with pytest.raises(C.UnsafeCheckpointError, match=f"{side}.*nested deeper than the limit of {C.MAX_JSON_DEPTH}"):
        C.resolve_user_entry(f"mine={ok}")
    # brackets inside strings do not count; escaped quotes do not end a string
    from agents.checkpoint import json_depth_ok

    assert json_depth_ok(b'["[[[[\\"[[[", {"a": "}}}"}]', 2) and not json_depth_ok(b'[{"a": [[1]]}]', 3)
    assert json_depth_ok(b'["\\\\", [[1]]]', 3) and not json_depth_ok(b'["\\\\", [[1]]]', 2)
    side.write_bytes(b'{"env_id": "smc_gym/CartPoleResidual-v0", "pad": "' + b"x" * C.MAX_SIDECAR_BYTES + b'"}')
    with pytest.raises(C.UnsafeCheckpointError, match=f"sidecar is .* over the limit of {C.MAX_SIDECAR_BYTES} bytes"):
        C.resolve_user_entry(f"mine={ok}")


def test_too_many_members_refused(tmp_path, ppo_residual):
    _, good = ppo_residual
    m = _members(good)
    m.update({f"junk/{i}": b"" for i in range(C.MAX_ZIP_ENTRIES + 1)})
    p = _write_zip(tmp_path / "many.zip", m)
    with pytest.raises(C.UnsafeCheckpointError, match=f"over the limit of {C.MAX_ZIP_ENTRIES} members"):
        C.read_checkpoint(p)


# ------------------------------------------------------------ sidecar types (issue item 6)
BAD_SIDECAR_VALUES = [
    ("rescale_action", "false", "true or false"),
    ("obs_indices", [0.0, 1.5], "list of integers"),
    ("obs_indices", "0,1", "list of integers"),
    ("activation_fn", 5, "one of"),
    ("activation_fn", "swish", "one of"),
    ("clip_obs", "x", "number > 0"),
    ("clip_obs", -1.0, "number > 0"),
    ("net_arch", "evil", "list of layer sizes"),
    ("net_arch", [64, "x"], "list of layer sizes"),
    ("net_arch", {"pi": [64], "evil": [1]}, "list of layer sizes"),
    ("agent_period", 1.5, "integer >= 1"),
    ("agent_period", True, "integer >= 1"),
    ("agent_period", 0, "integer >= 1"),
    ("residual", "yes", "true or false"),
    ("base_action_in_obs", 1, "true or false"),
    ("base", 3, "policy name"),
    ("base_kwargs", [1, 2], "JSON object"),
    ("scale", "big", "number >= 0"),
    ("scale", [1.0, -2.0], "number >= 0"),
    ("algo", "DQN", "one of"),
    ("obs_mean", ["a"], "list of finite numbers"),
    ("obs_var", [-1.0], "numbers >= 0"),
    ("epsilon", "tiny", "number >= 0"),
    ("env_id", 7, "string"),
]


@pytest.mark.parametrize("key,value,expected", BAD_SIDECAR_VALUES, ids=[f"{k}={v!r}" for k, v, _ in BAD_SIDECAR_VALUES])
def test_sidecar_value_types_checked_at_resolve(tmp_path, ppo_residual, key, value, expected):
    """A bad sidecar value is refused once, when the entry is resolved (before any episode),
    naming the file, the key and the expected type."""
    _, good = ppo_residual
    p = _rezip(good, tmp_path / "m.zip", {})
    side = Path(str(p) + ".json")
    d = {"env_id": "smc_gym/CartPoleResidual-v0", key: value}
    if key == "obs_mean":
        d["obs_var"] = [1.0]
    if key == "obs_var":
        d["obs_mean"] = [0.0]
    side.write_text(json.dumps(d))
    with pytest.raises(ValueError) as ei:
        C.resolve_user_entry(f"mine={p}")
    msg = str(ei.value)
    assert str(side) in msg and repr(key) in msg and expected in msg, msg


def test_sidecar_consistency_checked_at_resolve(tmp_path, ppo_residual):
    _, good = ppo_residual
    p = _rezip(good, tmp_path / "m.zip", {})
    side = Path(str(p) + ".json")
    cases = [
        ({"obs_mean": [0.0] * 8}, "go together"),
        ({"obs_mean": [0.0] * 8, "obs_var": [1.0] * 7}, "differ in length"),
        ({"obs_mean": [0.0] * 5, "obs_var": [1.0] * 5}, "obs_mean has 5 entries; the agent observation has 8"),
        ({"obs_indices": [0, 99]}, "out of range"),
        ({"scale": [1.0, 2.0]}, "scale has 2 entries"),
        ({"base": "cartpole/nope"}, "cartpole/nope"),
        ({"base_kwargs": {"no_such_gain": 1.0}}, "no_such_gain"),
    ]
    for extra, match in cases:
        side.write_text(json.dumps({"env_id": "smc_gym/CartPoleResidual-v0", **extra}))
        with pytest.raises(ValueError, match=match):
            C.resolve_user_entry(f"mine={p}")
    # null means the default; good values pass
    side.write_text(json.dumps({"env_id": "smc_gym/CartPoleResidual-v0", "rescale_action": None, "clip_obs": None,
                                "obs_mean": None, "algo": "ppo", "activation_fn": "TANH", "net_arch": {"pi": [64, 64], "vf": [64, 64]},
                                "obs_indices": None, "scale": 5, "agent_period": 1}))
    ue = C.resolve_user_entry(f"mine={p}")
    assert ue.spec.clip_obs == 10.0 and ue.spec.algo == "PPO" and ue.spec.scale == (5.0,) and not ue.spec.rescale_action


# ------------------------------------------- one activation table (agents.sb3_net, smc-train's names)
def test_every_activation_smc_train_accepts_is_scored(tmp_path):
    """Each ``policy_kwargs.activation_fn`` name train/runner.py accepts builds a model whose
    checkpoint the scorer rebuilds exactly (the scorer's and the shipped policies' table is one)."""
    from agents import learned, sb3_net
    from train import runner

    assert learned.ACTIVATIONS is sb3_net.ACTIVATIONS is C.ACTIVATIONS
    names = sorted(runner.ACTIVATIONS)
    assert "gelu" in names
    env = gym.wrappers.RescaleAction(gym.make("smc_gym/CartPole-v0", duration=1.0), -1.0, 1.0)
    obs = np.random.default_rng(2).normal(size=(4, 7))
    for name in names:
        pk = runner.policy_kwargs({"activation_fn": name, "net_arch": [16]})
        model = PPO("MlpPolicy", env, n_steps=32, batch_size=32, seed=0, device="cpu", policy_kwargs=pk)
        with torch.no_grad():
            model.policy.action_net.weight.mul_(50.0)
        p = tmp_path / f"{name}.zip"
        model.save(p)
        Path(str(p) + ".json").write_text(json.dumps(
            {"env_id": "smc_gym/CartPole-v0", "rescale_action": True, "activation_fn": name}))
        ue = C.resolve_user_entry(f"{name}={p}")
        assert ue.spec.activation_fn == name
        net = C.build_network(C.read_checkpoint(p), ue.spec, gym.make("smc_gym/CartPole-v0"))
        assert type(net.mlp_extractor.policy_net[1]) is type(model.policy.mlp_extractor.policy_net[1]), name
        for o in obs:
            np.testing.assert_allclose(net.predict(o, deterministic=True)[0], model.predict(o, deterministic=True)[0],
                                       rtol=0, atol=1e-6)
