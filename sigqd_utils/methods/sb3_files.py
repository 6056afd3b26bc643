"""Reading an SB3 / sb3-contrib model zip without running anything from it.

stable-baselines3's ``load`` unpickles the objects its zips store (the ``:serialized:``
entries of ``data``, and ``policy.pth`` with full pickle), so a zip made to do so runs
code on the reader's machine. This reader takes from the zip only plain values: the
JSON of ``data`` as JSON (never a ``:serialized:`` entry), and the weights of
``policy.pth`` with ``torch.load(..., weights_only=True)`` (tensors only). It checks the
archive before reading it (member names, sizes) and every weight's shape against the
MLP the JSON and the weights describe, and refuses anything else with one ValueError
naming the file and the problem. It never writes a file.

Known layouts (the deterministic actor):
PPO, A2C, TRPO ``mlp_extractor.policy_net.<i>`` then ``action_net``; ARS ``action_net.<i>``;
DQN ``q_net.q_net.<i>`` (the greedy action of its Q-values); QR-DQN
``quantile_net.quantile_net.<i>``, whose last layer's quantiles are averaged into one
output per action (the mean over quantiles that QR-DQN's greedy action takes, folded
into the weights: the same action up to rounding); SAC and TQC ``actor.latent_pi.<i>``
then ``actor.mu``, TD3 ``actor.mu.<i>``: squashed actors, whose one output the engine's
continuous environments turn into the action as SB3 does (``tanh``, then the action
bounds).
"""

from __future__ import annotations

import io
import json
import re
import zipfile
from pathlib import Path

import numpy as np

from sigqd_utils.engine.policy import MLP
from sigqd_utils.plumbing.checks import shown

MAX_DATA_BYTES = 4 << 20  # the JSON of ``data``
MAX_WEIGHTS_BYTES = 64 << 20  # ``policy.pth``, uncompressed
MAX_WIDTH = 4096  # units of one layer
MAX_LAYERS = 16
ACTIVATIONS = {"Tanh": "tanh", "ReLU": "relu"}  # torch.nn class -> the engine's name
DEFAULT_ACTIVATION = {"PPO": "tanh", "A2C": "tanh", "TRPO": "tanh", "ARS": "relu",
                      "DQN": "relu", "QR-DQN": "relu", "SAC": "relu", "TD3": "relu",
                      "TQC": "relu"}
# method -> (the hidden layers' key pattern, the head's prefix or None)
LAYOUTS = {"PPO": (r"mlp_extractor\.policy_net\.(\d+)\.(weight|bias)", "action_net"),
           "ARS": (r"action_net\.(\d+)\.(weight|bias)", None),
           "DQN": (r"q_net\.q_net\.(\d+)\.(weight|bias)", None),
           "QR-DQN": (r"quantile_net\.quantile_net\.(\d+)\.(weight|bias)", None),
           "SAC": (r"actor\.latent_pi\.(\d+)\.(weight|bias)", "actor.mu"),
           "TD3": (r"actor\.mu\.(\d+)\.(weight|bias)", None)}
LAYOUTS.update(A2C=LAYOUTS["PPO"], TRPO=LAYOUTS["PPO"], TQC=LAYOUTS["SAC"])
SQUASHED = ("SAC", "TD3", "TQC")  # continuous actions: tanh of the output, then the bounds
MODULES = {".ars.": "ARS", ".dqn.": "DQN", ".qrdqn.": "QR-DQN", ".sac.": "SAC",
           ".td3.": "TD3", ".tqc.": "TQC"}  # the policy's module -> the method


class AgentFileError(ValueError):
    """An agent file that is refused: the message names the file and the problem."""


def _member(z: zipfile.ZipFile, path: Path, name: str, limit: int) -> bytes:
    try:
        info = z.getinfo(name)
    except KeyError:
        raise AgentFileError(f"{path}: no '{name}' in the zip: not a model saved by "
                             f"stable-baselines3") from None
    if info.file_size > limit:
        raise AgentFileError(f"{path}: '{name}' unpacks to {info.file_size:,} bytes, more than "
                             f"the {limit:,} an MLP policy needs: refused")
    with z.open(info) as f:
        data = f.read(limit + 1)  # the header's size may lie: read no more than the limit
    if len(data) > limit:
        raise AgentFileError(f"{path}: '{name}' unpacks to more than {limit:,} bytes: refused")
    return data


def _method(data: dict) -> str:
    """The algorithm, from the plain values of ``data``: by its policy's module (ARS, DQN,
    QR-DQN, SAC, TD3, TQC), else PPO / A2C / TRPO by their hyperparameters (all three
    have an ActorCriticPolicy)."""
    module = str((data.get("policy_class") or {}).get("__module__", ""))
    found = [m for key, m in MODULES.items() if key in module]
    return found[0] if found else ("TRPO" if "cg_max_steps" in data
                                   else "PPO" if "clip_range" in data else "A2C")


def _activation(path: Path, data: dict, method: str) -> str:
    """The hidden activation: the readable name SB3 stores beside a serialized
    ``policy_kwargs``, else the method's default."""
    kwargs = data.get("policy_kwargs") or {}
    name = kwargs.get("activation_fn") if isinstance(kwargs, dict) else None
    if name is None:
        return DEFAULT_ACTIVATION[method]
    m = re.fullmatch(r"<class 'torch\.nn\.modules\.activation\.(\w+)'>", str(name))
    if m is None or m.group(1) not in ACTIVATIONS:
        raise AgentFileError(f"{path}: activation {name!r}: the engine runs tanh or relu MLPs")
    return ACTIVATIONS[m.group(1)]


def _weights(path: Path, blob: bytes) -> dict:
    import torch
    try:
        inner = zipfile.ZipFile(io.BytesIO(blob))
        if sum(i.file_size for i in inner.infolist()) > MAX_WEIGHTS_BYTES:
            raise AgentFileError(f"{path}: policy.pth holds more than {MAX_WEIGHTS_BYTES:,} "
                                 f"bytes: refused")
        state = torch.load(io.BytesIO(blob), map_location="cpu", weights_only=True)
    except AgentFileError:
        raise
    except Exception as err:  # noqa: BLE001 (torch raises many kinds; one line for the user)
        first = str(err).strip().splitlines()[0] if str(err).strip() else ""
        raise AgentFileError(f"{path}: policy.pth is not plain weights, refused "
                             f"({type(err).__name__}: {first[:160]})") from None
    if not isinstance(state, dict) or not all(
            isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in state.items()):
        raise AgentFileError(f"{path}: policy.pth is not a mapping of names to tensors")
    return state


def read_zip(path, obs_dim: int = 4, n_actions: int = 2, continuous: bool = False) -> dict:
    """The deterministic actor of the SB3 zip at ``path`` -> dict(method, hidden,
    activation, params (n_params,) float64 in the engine's flat layout), or
    AgentFileError. ``obs_dim``, ``n_actions`` and ``continuous``: the environment's
    (CartPole's 4, 2, False; Pendulum's 3, 1, True). ``path`` may also be the zip's bytes
    (``model.save`` into memory: how ``baselines.export_actor`` exports a live model)."""
    if isinstance(path, (bytes, bytearray)):
        source, where = io.BytesIO(path), "the model's zip"
    else:
        source = Path(path)
        where = shown(source)  # messages show ``where``: one line
    try:
        with zipfile.ZipFile(source) as z:
            bad = [i.filename for i in z.infolist() if i.filename.startswith("/")
                   or ".." in Path(i.filename).parts or "\\" in i.filename]
            if bad:
                raise AgentFileError(f"{where}: member {bad[0]!r} points outside the archive: "
                                     f"refused")
            raw = _member(z, where, "data", MAX_DATA_BYTES)
            blob = _member(z, where, "policy.pth", MAX_WEIGHTS_BYTES)
    except (zipfile.BadZipFile, EOFError, OSError) as err:
        raise AgentFileError(f"{where} is not a model saved by stable-baselines3 (not a "
                             f"readable zip: {err})") from None
    try:
        data = json.loads(raw)
    except (UnicodeDecodeError, ValueError):
        raise AgentFileError(f"{where}: its 'data' is not JSON: not a model saved by "
                             f"stable-baselines3") from None
    if not isinstance(data, dict):
        raise AgentFileError(f"{where}: its 'data' is not a JSON mapping")
    method = _method(data)
    if (method in SQUASHED) != bool(continuous):
        kinds = ("discrete", "continuous")
        raise AgentFileError(f"{where}: a {method} agent's actions are "
                             f"{kinds[method in SQUASHED]}, this environment's "
                             f"{kinds[bool(continuous)]}")
    activation = _activation(where, data, method)
    layers = _layers(where, _weights(where, blob), method)
    if method == "QR-DQN":
        layers[-1] = _mean_quantiles(where, *layers[-1], n_actions)
    sizes = (layers[0][0].shape[1], *(w.shape[0] for w, _ in layers))
    if sizes[0] != obs_dim or sizes[-1] != n_actions:
        raise AgentFileError(f"{where}: an MLP {' -> '.join(map(str, sizes))}; the engine runs "
                             f"{obs_dim} -> ... -> {n_actions}")
    mlp = MLP(hidden=sizes[1:-1], activation=activation, n_inputs=obs_dim,
              n_outputs=n_actions)
    flat = [(w.T[None], b[None]) for w, b in layers]
    return dict(method=method, hidden=mlp.hidden, activation=activation,
                params=mlp.flatten(flat)[0])


def _layers(path: Path, state: dict, method: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """[(W (out, in), b (out,)) float64] of the actor, in order, every shape checked."""
    pattern, head_name = LAYOUTS[method]
    found: dict[int, dict] = {}
    for key, tensor in state.items():
        m = re.fullmatch(pattern, key)
        if m:
            found.setdefault(int(m.group(1)), {})[m.group(2)] = tensor
    if head_name is not None:
        head = {k[len(head_name) + 1:]: v for k, v in state.items()
                if k in (f"{head_name}.weight", f"{head_name}.bias")}
        if len(head) == 2:
            found[max(found, default=-1) + 1] = head
    if not found or len(found) > MAX_LAYERS + 1:
        raise AgentFileError(f"{path}: policy.pth has {len(found)} actor layers of the "
                             f"{method} layout; the engine runs MLPs of 1 to {MAX_LAYERS} "
                             f"hidden layers")
    layers = []
    for i in sorted(found):
        w, b = found[i].get("weight"), found[i].get("bias")
        if w is None or b is None or w.ndim != 2 or b.shape != (w.shape[0],):
            raise AgentFileError(f"{path}: actor layer {i} is not a weight (out, in) with a "
                                 f"bias (out,)")
        if max(w.shape) > MAX_WIDTH:
            raise AgentFileError(f"{path}: actor layer {i} has shape {tuple(w.shape)}, wider "
                                 f"than {MAX_WIDTH}: refused")
        if layers and w.shape[1] != layers[-1][0].shape[0]:
            raise AgentFileError(f"{path}: actor layer {i} takes {w.shape[1]} inputs, the "
                                 f"layer before gives {layers[-1][0].shape[0]}")
        layers.append((w.detach().double().numpy(), b.detach().double().numpy()))
    if len(layers) < 2:
        raise AgentFileError(f"{path}: the actor has no hidden layer (the engine runs MLPs "
                             f"with 1 to {MAX_LAYERS} hidden layers)")
    return layers


def _mean_quantiles(path: Path, w: np.ndarray, b: np.ndarray, n_actions: int):
    """QR-DQN's last layer (n_quantiles * n_actions outputs, quantile-major, as its
    ``view(-1, n_quantiles, n_actions)``) -> one output per action: the quantiles' mean."""
    if w.shape[0] % n_actions:
        raise AgentFileError(f"{path}: QR-DQN's last layer has {w.shape[0]} outputs, not a "
                             f"multiple of the {n_actions} actions")
    q = w.shape[0] // n_actions
    return (w.reshape(q, n_actions, -1).mean(axis=0), b.reshape(q, n_actions).mean(axis=0))
