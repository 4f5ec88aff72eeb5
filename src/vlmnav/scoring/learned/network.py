"""The learned subgoal model's network, run with numpy on the CPU.

A small convolutional network with two branches, one per crop of
:mod:`~vlmnav.scoring.learned.inputs`, whose features join the scalars in a head of
fully connected layers. Each branch is a sequence of 2 x 2 stride-2 convolutions
(patches), 3 x 3 convolutions (zero padding 1, stride 1), ReLUs and 2 x 2 max-pools,
then a flattening in channel-row-column order (PyTorch's). The layers and their weights come from one
``.npz`` file (:class:`SubgoalModel`), written by the training command
(``vlmnav train``, the ``train`` extra: PyTorch is needed to train, never to run).

>>> rng = np.random.default_rng(0)
>>> layers = {"local": [["conv", 1, 2], ["relu"], ["pool"]], "wide": [["pool"]],
...           "head": [["linear", 2 * 2 * 2 + 1 * 1 * 1 + 1, 3]]}
>>> weights = init_weights(layers, rng)
>>> out = forward(layers, weights, rng.random((5, 1, 4, 4), np.float32),
...               rng.random((5, 1, 2, 2), np.float32), rng.random((5, 1), np.float32))
>>> out.shape
(5, 3)
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from vlmnav.errors import ConfigError
from vlmnav.scoring.learned.inputs import SCALAR_NAMES, InputSpec

#: Layers: ``["conv", in, out]`` (3 x 3, padding 1), ``["patch", in, out]`` (2 x 2, stride 2),
#: ``["relu"]``, ``["pool"]`` (2 x 2 max),
#: ``["linear", in, out]``. Branches ``local`` and ``wide`` end flattened; ``head`` takes
#: their features and the scalars, concatenated in that order.
Layers = dict[str, list[list[Any]]]

BUNDLED_MODEL = "subgoal_model.npz"
FORMAT = 1


def conv3x3(x: np.ndarray, w: np.ndarray, b: np.ndarray) -> np.ndarray:
    """3 x 3 convolution (cross-correlation, as PyTorch's ``Conv2d``), zero padding 1, on
    ``x`` of shape ``(n, H, W, C)`` (channels last); ``w`` ``(out, C, 3, 3)``.

    >>> x = np.zeros((1, 3, 3, 1), np.float32); x[0, 1, 1, 0] = 1.0
    >>> w = np.arange(9, dtype=np.float32).reshape(1, 1, 3, 3)
    >>> conv3x3(x, w, np.zeros(1, np.float32))[0, :, :, 0].tolist()    # the kernel, flipped
    [[8.0, 7.0, 6.0], [5.0, 4.0, 3.0], [2.0, 1.0, 0.0]]
    """
    n, h, wd, c = x.shape
    out_c = w.shape[0]
    padded = np.pad(x, ((0, 0), (1, 1), (1, 1), (0, 0)))
    windows = np.lib.stride_tricks.sliding_window_view(padded, (3, 3), axis=(1, 2))  # (n, H, W, C, 3, 3)
    cols = windows.reshape(n * h * wd, c * 9)
    out = cols @ w.reshape(out_c, c * 9).T + b
    return out.reshape(n, h, wd, out_c)


def patch2x2(x: np.ndarray, w: np.ndarray, b: np.ndarray) -> np.ndarray:
    """2 x 2 convolution with stride 2 (PyTorch's ``Conv2d(kernel_size=2, stride=2)``) of
    ``(n, H, W, C)``: each 2 x 2 patch to one output pixel; ``w`` ``(out, C, 2, 2)``.

    >>> x = np.arange(16.0, dtype=np.float32).reshape(1, 4, 4, 1)
    >>> patch2x2(x, np.ones((1, 1, 2, 2), np.float32), np.zeros(1, np.float32))[0, :, :, 0].tolist()
    [[10.0, 18.0], [42.0, 50.0]]
    """
    n, h, wd, c = x.shape
    out_c = w.shape[0]
    patches = x.reshape(n, h // 2, 2, wd // 2, 2, c).transpose(0, 1, 3, 5, 2, 4)  # (n, H/2, W/2, C, 2, 2)
    out = patches.reshape(n * (h // 2) * (wd // 2), c * 4) @ w.reshape(out_c, c * 4).T + b
    return out.reshape(n, h // 2, wd // 2, out_c)


def max_pool2(x: np.ndarray) -> np.ndarray:
    """2 x 2 max-pooling, stride 2, of ``(n, H, W, C)`` (odd rows or columns dropped).

    >>> max_pool2(np.arange(16.0).reshape(1, 4, 4, 1))[0, :, :, 0].tolist()
    [[5.0, 7.0], [13.0, 15.0]]
    """
    n, h, w, c = x.shape
    x = x[:, : h - h % 2, : w - w % 2]
    return x.reshape(n, h // 2, 2, w // 2, 2, c).max(axis=(2, 4))


def _branch(layers: list[list[Any]], weights: dict[str, np.ndarray], prefix: str, x: np.ndarray) -> np.ndarray:
    """Run a crop branch on ``x`` ``(n, C, H, W)``; flattened features ``(n, F)``."""
    h = np.ascontiguousarray(x.transpose(0, 2, 3, 1))
    for i, layer in enumerate(layers):
        kind = layer[0]
        if kind == "conv":
            h = conv3x3(h, weights[f"{prefix}.{i}.weight"], weights[f"{prefix}.{i}.bias"])
        elif kind == "patch":
            h = patch2x2(h, weights[f"{prefix}.{i}.weight"], weights[f"{prefix}.{i}.bias"])
        elif kind == "relu":
            h = np.maximum(h, 0.0)
        elif kind == "pool":
            h = max_pool2(h)
        else:
            raise ConfigError(f"unknown layer {kind!r} in the {prefix} branch")
    return h.transpose(0, 3, 1, 2).reshape(len(h), -1)  # PyTorch's flattening order


def forward(
    layers: Layers, weights: dict[str, np.ndarray], local: np.ndarray, wide: np.ndarray, scalars: np.ndarray
) -> np.ndarray:
    """The network's raw outputs ``(n, out)`` for float inputs (see :func:`network_input`)."""
    h = np.concatenate(
        [_branch(layers["local"], weights, "local", local), _branch(layers["wide"], weights, "wide", wide), scalars],
        axis=1,
    ).astype(np.float32, copy=False)
    for i, layer in enumerate(layers["head"]):
        kind = layer[0]
        if kind == "linear":
            h = h @ weights[f"head.{i}.weight"].T + weights[f"head.{i}.bias"]
        elif kind == "relu":
            h = np.maximum(h, 0.0)
        else:
            raise ConfigError(f"unknown layer {kind!r} in the head")
    return h


def init_weights(layers: Layers, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Random weights (He-scaled) for ``layers``: for tests and examples."""
    out = {}
    for prefix, seq in layers.items():
        for i, layer in enumerate(seq):
            if layer[0] in ("conv", "patch"):
                size = 3 if layer[0] == "conv" else 2
                fan_in = layer[1] * size * size
                out[f"{prefix}.{i}.weight"] = (
                    rng.standard_normal((layer[2], layer[1], size, size)) * np.sqrt(2 / fan_in)
                ).astype(np.float32)
                out[f"{prefix}.{i}.bias"] = np.zeros(layer[2], np.float32)
            elif layer[0] == "linear":
                out[f"{prefix}.{i}.weight"] = (rng.standard_normal((layer[2], layer[1])) * np.sqrt(2 / layer[1])).astype(np.float32)
                out[f"{prefix}.{i}.bias"] = np.zeros(layer[2], np.float32)
    return out


@dataclass
class SubgoalModel:
    """A trained subgoal model: input spec, layers, weights, and how it was made.

    ``temperature_m`` turns expected costs into beliefs (calibrated on held-out
    decisions, see :mod:`vlmnav.scoring.learned.scorer`); ``meta`` keeps the training
    record (data, command, seed, validation figures).
    """

    spec: InputSpec
    layers: Layers
    weights: dict[str, np.ndarray]
    temperature_m: float = 2.0
    meta: dict[str, Any] = field(default_factory=dict)

    def outputs(self, local: np.ndarray, wide: np.ndarray, scalars: np.ndarray) -> np.ndarray:
        return forward(self.layers, self.weights, local, wide, scalars)

    def save(self, path: str | Path) -> Path:
        """Write the model to ``path`` (``.npz``, compressed)."""
        path = Path(path)
        header = {
            "format": FORMAT,
            "input": self.spec.to_dict(),
            "scalars": list(SCALAR_NAMES),
            "layers": self.layers,
            "temperature_m": self.temperature_m,
            "meta": self.meta,
        }
        np.savez_compressed(path, __header__=np.array(json.dumps(header)), **self.weights)
        return path


def load_subgoal_model(path: str | Path | None = None) -> SubgoalModel:
    """The subgoal model in ``path``, or the one bundled with vlmnav.

    Raises :class:`~vlmnav.errors.ConfigError` naming the file when it cannot be read,
    is not a subgoal model, or was made for other inputs than this version's.
    """
    if path is None:
        source = resources.files("vlmnav.data").joinpath(BUNDLED_MODEL)
        where = f"the bundled {BUNDLED_MODEL}"
    else:
        source, where = Path(path), str(path)
    try:
        with source.open("rb") as f, np.load(f, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except (OSError, ValueError, EOFError) as exc:
        raise ConfigError(f"cannot read the subgoal model {where}: {exc}") from None
    try:
        header = json.loads(str(arrays.pop("__header__")))
    except (KeyError, json.JSONDecodeError):
        raise ConfigError(f"{where} is not a vlmnav subgoal model (no header)") from None
    if header.get("format") != FORMAT:
        raise ConfigError(f"the subgoal model {where} has format {header.get('format')!r}, this version reads {FORMAT}")
    if tuple(header.get("scalars", ())) != SCALAR_NAMES:
        raise ConfigError(
            f"the subgoal model {where} takes the scalars {header.get('scalars')}, this version gives "
            f"{list(SCALAR_NAMES)}: train it again (vlmnav train)"
        )
    try:
        spec = InputSpec(**header["input"])
        layers = header["layers"]
        model = SubgoalModel(spec, layers, arrays, float(header["temperature_m"]), header.get("meta", {}))
        _check_shapes(model)
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(f"the subgoal model {where} is not valid: {exc}") from None
    return model


def _check_shapes(model: SubgoalModel) -> None:
    """Run the network once on zeros: a layer that does not fit raises ``ValueError``."""
    s = model.spec
    out = model.outputs(
        np.zeros((1, 3, s.local_px, s.local_px), np.float32),
        np.zeros((1, 3, s.wide_px, s.wide_px), np.float32),
        np.zeros((1, len(SCALAR_NAMES)), np.float32),
    )
    if out.shape not in ((1, 3), (1, 4)):
        raise ValueError(f"the network gives {out.shape[1]} outputs, not 3 or 4")
