"""Symmetric int8 weight quantisation of an actor and what it costs in accuracy.

Weights are int8 with symmetric scales (s = max |w| / 127 per tensor, or per output row);
biases and activations stay float32 (weight-only quantisation). With round-to-nearest every
weight error is at most s/2; :func:`quantisation_error_bound` propagates
|W - W_q| |x| + |W_q| delta layer by layer (ReLU and tanh are 1-Lipschitz), a rigorous bound
on |actor - quantised actor| per output, and :func:`quantisation_error_std` its first-order
statistical counterpart. :mod:`~maup_mj.train.c_export` writes the quantised layers as C.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from torch import nn


@dataclass(frozen=True)
class QuantisedLayer:
    """One affine layer with int8 weights: y = act(scale * (q @ x) + bias).

    Attributes:
        q: (out, in) int8 weights.
        scale: (out,) float32 scales (all equal for per-tensor quantisation).
        bias: (out,) float32.
        activation: "relu" or "tanh".
        weight: (out, in) float32 original weights (for the error bound).
    """

    q: np.ndarray
    scale: np.ndarray
    bias: np.ndarray
    activation: str
    weight: np.ndarray

    @property
    def per_channel(self) -> bool:
        """True if the scales differ between rows."""
        return bool(np.any(self.scale != self.scale[0]))


def quantise_layer(
    weight: np.ndarray, bias: np.ndarray, activation: str, per_channel: bool
) -> QuantisedLayer:
    """Symmetric int8 quantisation q = round(w / s), s = max|w| / 127 (per tensor or row).

    All-zero rows or tensors get s = 1 (their q is 0 anyway).
    """
    weight = np.asarray(weight, dtype=np.float32)
    peak = (
        np.abs(weight).max(axis=1)
        if per_channel
        else np.full(weight.shape[0], np.abs(weight).max())
    )
    scale = np.where(peak > 0.0, peak / 127.0, 1.0).astype(np.float32)
    q = np.clip(np.rint(weight / scale[:, None]), -127, 127).astype(np.int8)
    return QuantisedLayer(
        q=q,
        scale=scale,
        bias=np.asarray(bias, dtype=np.float32),
        activation=activation,
        weight=weight,
    )


def quantise_member(member: nn.Sequential, per_channel: bool) -> list[QuantisedLayer]:
    """Quantise a ``Linear, ReLU, Linear, ReLU, Linear, Tanh`` actor (Actor.member)."""
    linear = [m for m in member if isinstance(m, nn.Linear)]
    activations = ["relu"] * (len(linear) - 1) + ["tanh"]
    return [
        quantise_layer(layer.weight.detach().numpy(), layer.bias.detach().numpy(), act, per_channel)
        for layer, act in zip(linear, activations, strict=True)
    ]


def _activate(z: np.ndarray, activation: str) -> np.ndarray:
    return np.maximum(z, 0.0) if activation == "relu" else np.tanh(z)


def quantised_forward(layers: list[QuantisedLayer], obs: np.ndarray) -> np.ndarray:
    """What the generated C computes, in float64: (N, obs_dim) -> (N, 3)."""
    x = np.asarray(obs, dtype=np.float64)
    for layer in layers:
        z = (x @ layer.q.astype(np.float64).T) * layer.scale + layer.bias
        x = _activate(z, layer.activation)
    return x


def float_forward(layers: list[QuantisedLayer], obs: np.ndarray) -> np.ndarray:
    """The unquantised actor in float64: (N, obs_dim) -> (N, 3)."""
    x = np.asarray(obs, dtype=np.float64)
    for layer in layers:
        x = _activate(x @ layer.weight.astype(np.float64).T + layer.bias, layer.activation)
    return x


def quantisation_error_bound(layers: list[QuantisedLayer], obs: np.ndarray) -> np.ndarray:
    """Rigorous bound on |float actor - quantised actor| per input and output, (N, 3).

    With x the float activations and delta the bound on their error, one layer gives
    |z - z_q| <= |W - s q| |x| + |s q| delta; ReLU and tanh do not increase it.
    """
    x = np.asarray(obs, dtype=np.float64)
    delta = np.zeros_like(x)
    for layer in layers:
        dequantised = layer.q.astype(np.float64) * layer.scale[:, None]
        error = np.abs(layer.weight.astype(np.float64) - dequantised)
        delta = np.abs(x) @ error.T + delta @ np.abs(dequantised).T
        x = _activate(x @ layer.weight.astype(np.float64).T + layer.bias, layer.activation)
    return delta


def quantisation_error_std(layers: list[QuantisedLayer], obs: np.ndarray) -> np.ndarray:
    """First-order estimate of the std of the quantisation error per input and output, (N, 3).

    Treats each rounding error as independent and uniform on [-s/2, s/2] (variance
    s^2 / 12), so pre-activation j of layer l gets variance s_j^2 / 12 * sum_i x_i^2, and
    carries it to the output through the network's Jacobian (ReLU' = 1 on active units,
    tanh' = 1 - tanh^2). A tolerance of a few standard deviations is the practical
    counterpart of the worst-case :func:`quantisation_error_bound`.
    """
    x = np.asarray(obs, dtype=np.float64)
    inputs, slopes = [], []
    for layer in layers:
        inputs.append(x)
        z = x @ layer.weight.astype(np.float64).T + layer.bias
        x = _activate(z, layer.activation)
        slopes.append(
            (z > 0.0).astype(float) if layer.activation == "relu" else 1.0 - np.tanh(z) ** 2
        )
    n, out = x.shape
    variance = np.zeros((n, out))
    jacobian = np.zeros((n, out, out))  # d y / d (activation output of the current layer)
    jacobian[:] = np.eye(out)
    for index in range(len(layers) - 1, -1, -1):
        layer = layers[index]
        to_pre = jacobian * slopes[index][:, None, :]  # d y / d z_l
        noise = (layer.scale.astype(np.float64) ** 2 / 12.0)[None, :] * np.sum(
            inputs[index] ** 2, axis=1
        )[:, None]
        variance += np.einsum("noj,nj->no", to_pre**2, noise)
        jacobian = to_pre @ layer.weight.astype(np.float64)
    return np.sqrt(variance)
