"""Reading an SB3 / sb3-contrib model zip without running anything from it.

stable-baselines3's ``load`` unpickles the objects its zips store (the ``:serialized:``
entries of ``data``, and ``policy.pth`` with full pickle), so a zip made to do so runs
code on the reader's machine. This reader takes from the zip only plain values: the
JSON of ``data`` as JSON (never a ``:serialized:`` entry), and the weights of
``policy.pth`` with ``torch.load(..., weights_only=True)`` (tensors only). It checks the
archive before reading it (member names, sizes) and every weight's shape against the
MLP the JSON and the weights describe, and refuses anything else with one ValueError
naming the file and the problem. It never writes a file.

Known layouts (the deterministic actor, as ``baselines.export_mlp`` exports a live model):
PPO, A2C, TRPO ``mlp_extractor.policy_net.<i>`` then ``action_net``; ARS ``action_net.<i>``.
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
DEFAULT_ACTIVATION = {"PPO": "tanh", "A2C": "tanh", "TRPO": "tanh", "ARS": "relu"}
LAYOUTS = {"actor_critic": r"mlp_extractor\.policy_net\.(\d+)\.(weight|bias)",
           "ars": r"action_net\.(\d+)\.(weight|bias)"}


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
    """PPO, A2C, TRPO or ARS from the plain values of ``data``: ARS by its policy's module,
    PPO / A2C / TRPO by their hyperparameters (all three have an ActorCriticPolicy)."""
    module = str((data.get("policy_class") or {}).get("__module__", ""))
    return ("ARS" if ".ars." in module else "TRPO" if "cg_max_steps" in data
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


def read_zip(path, obs_dim: int = 4, n_actions: int = 2) -> dict:
    """The deterministic actor of the SB3 zip at ``path`` -> dict(method, hidden,
    activation, params (n_params,) float64 in the engine's flat layout), or
    AgentFileError. ``obs_dim`` and ``n_actions``: the environment's (CartPole's 4, 2)."""
    path, where = Path(path), shown(path)  # messages show ``where``: one line
    try:
        with zipfile.ZipFile(path) as z:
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
    activation = _activation(where, data, method)
    layers = _layers(where, _weights(where, blob), method)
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
    pattern = LAYOUTS["ars" if method == "ARS" else "actor_critic"]
    found: dict[int, dict] = {}
    for key, tensor in state.items():
        m = re.fullmatch(pattern, key)
        if m:
            found.setdefault(int(m.group(1)), {})[m.group(2)] = tensor
    if method != "ARS":
        head = {k[len("action_net."):]: v for k, v in state.items()
                if k in ("action_net.weight", "action_net.bias")}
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
