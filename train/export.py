"""Deploy a trained actor: ``maup-mj export`` to ONNX or to self-contained C.

Each UAV flies its own actor, so every export is per UAV (``--uav k``, or all of them).

ONNX (``--format onnx``): ``actor_uav{k}.onnx`` mapping "observation" (N, obs_dim) float32
to "action" (N, 3) in [-1, 1], exported with ``torch.onnx.export``: one self-contained file
per UAV (weights stored inside the model, no ``.onnx.data`` beside it), written without the
exporter's log and deprecation chatter (errors still surface).

C (``--format c``): ``maup_u{k}_actor.h`` and ``maup_u{k}_actor.c``, plain C99 for a
microcontroller with a floating-point unit: no malloc, no I/O, fixed-size static buffers,
weights in flash as ``static const``. Weights are int8 with symmetric scales
(s = max |w| / 127 per tensor, or per output row with ``--quant per-channel``); biases and
activations stay float32 (weight-only quantisation: 4x smaller weights, no accuracy loss
from activation quantisation). ``--layout csr`` stores pruned layers as compressed sparse
rows (int8 values, uint8/uint16 column indices, row pointers), which pays off above
roughly 50 % sparsity. The generated API (prefix ``maup_u{k}_``):

* ``observation(own_xy_m, other_xy_m, slot, own_velocity_mps, obs)``: the observation
  normalisation of :mod:`maup_mj.task` from positions [m], the slot index and (MuJoCo
  policies) velocity [m/s], with the scenario constants of the checkpoint baked in;
* ``forward(obs, action)``: the actor;
* ``decode(action, &direction_rad, &distance_m)``: the action mapping of
  :mod:`maup_mj.actions`.

Accuracy: with round-to-nearest, every weight error is at most s/2. For one input,
:func:`quantisation_error_bound` propagates |W - W_q| |x| + |W_q| delta layer by layer
(ReLU and tanh are 1-Lipschitz), a rigorous bound on |actor - quantised actor| per output.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from maup_mj.train.checkpoint import (
    build_actor,
    checkpoint_config,
    load_checkpoint,
    save_checkpoint,
)
from maup_mj.train.size import index_bytes
from torch import nn

from maup_mj import atomic  # reliability (issue 12): atomic file output

FORMATS = ("onnx", "c", "policy")
"""'onnx' and 'c' export actors per UAV; 'policy' writes one deployable checkpoint (actors
and metadata, no critics, target networks or optimiser state: a few KB instead of ~650 KB),
which every ``--policy`` option accepts."""
QUANT_MODES = ("per-tensor", "per-channel")
LAYOUTS = ("dense", "csr")
_C_INT_TYPES = {1: "uint8_t", 2: "uint16_t", 4: "uint32_t"}


# --------------------------------------------------------------------- quantisation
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


# --------------------------------------------------------------------- ONNX
_EXPORTER_LOGGERS = ("torch.onnx", "torch.export", "torch._export", "onnxscript")
"""Loggers of the ONNX exporter (e.g. "torchvision is not installed. Skipping ..." warnings)."""


@contextlib.contextmanager
def _quiet_onnx_exporter() -> Iterator[None]:
    """Raise the exporter's loggers to ERROR and drop its Future/Deprecation warnings."""
    loggers = [logging.getLogger(name) for name in _EXPORTER_LOGGERS]
    levels = [logger.level for logger in loggers]
    for logger in loggers:
        logger.setLevel(logging.ERROR)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FutureWarning)
            warnings.simplefilter("ignore", DeprecationWarning)
            yield
    finally:
        for logger, level in zip(loggers, levels, strict=True):
            logger.setLevel(level)


def export_onnx(member: nn.Sequential, obs_dim: int, path: Path) -> Path:
    """Write one UAV's actor as one self-contained ONNX file.

    "observation" (N, obs_dim) float32 -> "action" (N, 3); the weights are stored inside the
    file (``external_data=False``), so copying the one file is enough.
    """
    member = member.eval()
    example = torch.zeros(2, obs_dim)
    with atomic.atomic_path(path) as temporary, _quiet_onnx_exporter():
        torch.onnx.export(
            member,
            (example,),
            str(temporary),
            input_names=["observation"],
            output_names=["action"],
            dynamic_shapes=({0: torch.export.Dim("batch")},),
            dynamo=True,
            external_data=False,
            verbose=False,
        )
    return path


# --------------------------------------------------------------------- C
def _c_float(value: float) -> str:
    text = f"{float(np.float32(value)):.9g}"
    if "e" not in text and "." not in text and "inf" not in text and "nan" not in text:
        text += ".0"
    return text + "f"


def _c_array(kind: str, name: str, values: np.ndarray, per_line: int = 12) -> str:
    flat = np.asarray(values).ravel()
    if flat.size == 0:
        flat = np.zeros(1, dtype=flat.dtype)  # C forbids empty arrays; never read
    if kind == "float":
        items = [_c_float(v) for v in flat]
    else:
        items = [str(int(v)) for v in flat]
    lines = [", ".join(items[i : i + per_line]) for i in range(0, len(items), per_line)]
    body = ",\n    ".join(lines)
    return f"static const {kind} {name}[{flat.size}] = {{\n    {body}\n}};\n"


def _observation_code(prefix: str, layout: list[tuple[str, int]], scenario: dict[str, Any]) -> str:
    """C body of ``<prefix>observation`` for the checkpoint's observation layout."""
    from maup_mj.task import POSITION_OBS_LIMIT, VELOCITY_OBS_LIMIT

    side = _c_float(scenario["area_side_m"])
    lines = []
    offset = 0
    for name, size in layout:
        if name == "own_position":
            lines.append(
                f"    for (i = 0; i < 2; ++i) obs[{offset} + i] = clampf(2.0f * own_xy_m[i] / {side} - 1.0f, {_c_float(POSITION_OBS_LIMIT)});"
            )
        elif name == "other_positions":
            if size:
                lines.append(
                    f"    for (i = 0; i < {size}; ++i) obs[{offset} + i] = clampf(2.0f * other_xy_m[i] / {side} - 1.0f, {_c_float(POSITION_OBS_LIMIT)});"
                )
        elif name == "time_fraction":
            lines.append(f"    obs[{offset}] = (float)slot / {_c_float(scenario['n_slots'])};")
        elif name == "own_velocity":
            speed = _c_float(scenario["speed_mps"])
            lines.append(
                f"    for (i = 0; i < 3; ++i) obs[{offset} + i] = clampf(own_velocity_mps[i] / {speed}, {_c_float(VELOCITY_OBS_LIMIT)});"
            )
        else:
            raise ValueError(
                f"observation field {name!r} has no C normalisation; known: own_position, other_positions, time_fraction, own_velocity"
            )
        offset += size
    return "\n".join(lines)


def _layer_code(
    prefix: str, index: int, layer: QuantisedLayer, layout: str
) -> tuple[str, str, int]:
    """(static arrays, call statement, bytes of the arrays) of one layer."""
    name = f"{prefix}l{index}"
    out_features, in_features = layer.q.shape
    scales = layer.scale if layer.per_channel else layer.scale[:1]
    arrays = _c_array("float", f"{name}_scale", scales) + _c_array(
        "float", f"{name}_bias", layer.bias
    )
    size = 4 * (scales.size + layer.bias.size)
    act = {"relu": 1, "tanh": 2}[layer.activation]
    per_channel = 1 if layer.per_channel else 0
    if layout == "dense":
        arrays = _c_array("int8_t", f"{name}_w", layer.q) + arrays
        size += layer.q.size
        call = f"dense({name}_w, {name}_scale, {per_channel}, {name}_bias, %s, {in_features}, {out_features}, {act}, %s);"
        return arrays, call, size
    rows, cols = np.nonzero(layer.q)
    values = layer.q[rows, cols]
    pointers = np.searchsorted(rows, np.arange(out_features + 1))
    col_bytes = index_bytes(in_features - 1)
    ptr_bytes = index_bytes(values.size)
    arrays = (
        _c_array("int8_t", f"{name}_val", values)
        + _c_array(_C_INT_TYPES[col_bytes], f"{name}_col", cols)
        + _c_array(_C_INT_TYPES[ptr_bytes], f"{name}_ptr", pointers)
        + arrays
    )
    size += values.size + col_bytes * values.size + ptr_bytes * (out_features + 1)
    call = (
        f"for (o = 0; o < {out_features}; ++o) {{\n"
        f"        float acc = 0.0f;\n"
        f"        for (k = {name}_ptr[o]; k < {name}_ptr[o + 1]; ++k) acc += (float){name}_val[k] * %s[{name}_col[k]];\n"
        f"        %s[o] = activate(acc * {name}_scale[{'o' if per_channel else '0'}] + {name}_bias[o], {act});\n"
        f"    }}"
    )
    return arrays, call, size


C_HEADER = """/* {title}
 * Generated by `maup-mj export` from {source} (maup-mj {version}); do not edit.
 * Algorithm {algo}, hidden width {hidden}, UAV {uav} of {n_uavs}, {quant} int8 weights, {layout} layout.
 * Observation layout: {layout_text}.
 * Plain C99, no dynamic memory; not re-entrant (static activation buffers).
 */
#ifndef {guard}
#define {guard}

#ifdef __cplusplus
extern "C" {{
#endif

#define {macro}OBS_DIM {obs_dim}
#define {macro}ACTION_DIM {action_dim}
#define {macro}HIDDEN {hidden}
#define {macro}N_UAVS {n_uavs}
#define {macro}WEIGHT_BYTES {weight_bytes}

/* Scenario constants the policy was trained with (SI units). */
#define {macro}AREA_SIDE_M {area}
#define {macro}N_SLOTS {n_slots}
#define {macro}MAX_DISTANCE_M {d_max}
#define {macro}SPEED_MPS {speed}

/* Observation of this UAV from its position own_xy_m[2] [m], the other UAVs' positions
 * other_xy_m[2 * (N_UAVS - 1)] [m] (agent order, may be NULL if N_UAVS == 1), the slot index
 * (0 .. N_SLOTS) and, for policies trained on the MuJoCo backend, own_velocity_mps[3] [m/s]
 * (ignored otherwise, may be NULL). */
void {prefix}observation(const float own_xy_m[2], const float *other_xy_m, int slot,
                         const float *own_velocity_mps, float obs[{macro}OBS_DIM]);

/* Actor: action[3] in [-1, 1] from obs[OBS_DIM]. Returns 0. */
int {prefix}forward(const float obs[{macro}OBS_DIM], float action[{macro}ACTION_DIM]);

/* Action mapping: direction atan2(a_y, a_x) in [0, 2 pi) [rad], distance d_max (a_d + 1) / 2 [m]. */
void {prefix}decode(const float action[{macro}ACTION_DIM], float *direction_rad, float *distance_m);

#ifdef __cplusplus
}}
#endif

#endif /* {guard} */
"""

C_DENSE_HELPER = """static void dense(const int8_t *w, const float *scale, int per_channel, const float *bias,
                  const float *x, int n_in, int n_out, int kind, float *y) {
    int o, i;
    for (o = 0; o < n_out; ++o) {
        const int8_t *row = w + o * n_in;
        float acc = 0.0f;
        for (i = 0; i < n_in; ++i) acc += (float)row[i] * x[i];
        y[o] = activate(acc * scale[per_channel ? o : 0] + bias[o], kind);
    }
}
"""

C_SOURCE = """/* {title}: implementation. Generated by `maup-mj export`; do not edit. */
#include "{header}"

#include <math.h>
#include <stdint.h>

{arrays}
static float {prefix}h1[{hidden}];
static float {prefix}h2[{hidden}];

static float clampf(float x, float limit) {{
    return x > limit ? limit : (x < -limit ? -limit : x);
}}

static float activate(float z, int kind) {{
    if (kind == 1) return z > 0.0f ? z : 0.0f;
    if (kind == 2) return tanhf(z);
    return z;
}}

{dense_helper}
void {prefix}observation(const float own_xy_m[2], const float *other_xy_m, int slot,
                         const float *own_velocity_mps, float obs[{macro}OBS_DIM]) {{
    int i;
    (void)other_xy_m;
    (void)own_velocity_mps;
{observation}
    (void)i;
}}

int {prefix}forward(const float obs[{macro}OBS_DIM], float action[{macro}ACTION_DIM]) {{
    int o;
    unsigned k;
    (void)o;
    (void)k;
    {call1}
    {call2}
    {call3}
    return 0;
}}

void {prefix}decode(const float action[{macro}ACTION_DIM], float *direction_rad, float *distance_m) {{
    float w = atan2f(action[1], action[0]);
    if (w < 0.0f) w += 6.28318531f;
    *direction_rad = w;
    *distance_m = {d_max} * 0.5f * (action[2] + 1.0f);
}}
"""


def export_c(
    checkpoint: dict[str, Any],
    uav: int,
    out_dir: Path,
    *,
    per_channel: bool = False,
    layout: str = "dense",
    source: str = "a checkpoint",
) -> dict[str, Any]:
    """Write ``maup_u{uav}_actor.h/.c`` for one UAV; return paths and sizes.

    Raises:
        ValueError: bad UAV index or layout, or an observation field without C support.
    """
    if layout not in LAYOUTS:
        raise ValueError(f"layout = {layout!r}; expected one of {list(LAYOUTS)}")
    actor = build_actor(checkpoint)
    member = actor.member(uav)
    layers = quantise_member(member, per_channel)
    config = checkpoint_config(checkpoint)
    scenario = {
        "area_side_m": config.scenario.area_side_m,
        "n_slots": config.scenario.n_slots,
        "speed_mps": config.scenario.speed_mps,
        "max_distance_m": config.scenario.max_distance_m,
    }
    obs_layout = [(str(n), int(s)) for n, s in (checkpoint.get("obs_layout") or [])]
    if sum(size for _, size in obs_layout) != checkpoint["obs_dim"]:
        raise ValueError(
            f"checkpoint obs_layout {obs_layout} does not add up to obs_dim = {checkpoint['obs_dim']}"
        )
    prefix = f"maup_u{uav}_"
    macro = prefix.upper()
    buffers = ["obs", f"{prefix}h1", f"{prefix}h2", "action"]
    arrays, calls, weight_bytes = [], [], 0
    for index, layer in enumerate(layers):
        layer_arrays, call, size = _layer_code(prefix, index + 1, layer, layout)
        source_buffer, target_buffer = buffers[index], buffers[index + 1]
        arrays.append(layer_arrays)
        weight_bytes += size
        calls.append(call % (source_buffer, target_buffer))
    header_name = f"{prefix}actor.h"
    title = f"MAUP actor of UAV {uav}"
    values = {
        "title": title,
        "source": source,
        "version": (checkpoint.get("code_version") or {}).get("maup_mj", "?"),
        "algo": checkpoint["algo"],
        "hidden": checkpoint["hidden"],
        "uav": uav,
        "n_uavs": checkpoint["n_uavs"],
        "quant": "per-channel" if per_channel else "per-tensor",
        "layout": layout,
        "layout_text": ", ".join(f"{n} ({s})" for n, s in obs_layout),
        "guard": f"{macro}ACTOR_H",
        "macro": macro,
        "prefix": prefix,
        "obs_dim": checkpoint["obs_dim"],
        "action_dim": checkpoint["action_dim"],
        "weight_bytes": weight_bytes,
        "area": _c_float(scenario["area_side_m"]),
        "n_slots": scenario["n_slots"],
        "d_max": _c_float(scenario["max_distance_m"]),
        "speed": _c_float(scenario["speed_mps"]),
        "header": header_name,
        "arrays": "\n".join(arrays),
        "observation": _observation_code(prefix, obs_layout, scenario),
        "dense_helper": C_DENSE_HELPER if layout == "dense" else "",
        "call1": calls[0],
        "call2": calls[1],
        "call3": calls[2],
    }
    out_dir.mkdir(parents=True, exist_ok=True)
    header_path = out_dir / header_name
    source_path = out_dir / f"{prefix}actor.c"
    atomic.write_text(header_path, C_HEADER.format(**values))  # reliability (issue 12)
    atomic.write_text(source_path, C_SOURCE.format(**values))  # reliability (issue 12)
    return {
        "uav": uav,
        "header": str(header_path),
        "source": str(source_path),
        "weight_bytes": weight_bytes,
        "layers": layers,
    }


# --------------------------------------------------------------------- command line
def export_checkpoint(
    checkpoint_path: str,
    fmt: str,
    out_dir: str,
    *,
    uav: int | None = None,
    quant: str = "per-tensor",
    layout: str = "dense",
) -> list[dict[str, Any]]:
    """Export one or all UAVs' actors of a checkpoint; returns one record per file set."""
    if fmt not in FORMATS:
        raise ValueError(f"format = {fmt!r}; expected one of {list(FORMATS)}")
    if quant not in QUANT_MODES:
        raise ValueError(f"quant = {quant!r}; expected one of {list(QUANT_MODES)}")
    checkpoint = load_checkpoint(checkpoint_path)
    n_uavs = checkpoint["n_uavs"]
    if uav is not None and not 0 <= uav < n_uavs:
        raise ValueError(
            f"--uav {uav} outside [0, {n_uavs - 1}] (the checkpoint has {n_uavs} UAVs)"
        )
    uavs = [uav] if uav is not None else list(range(n_uavs))
    out = Path(out_dir)
    if fmt == "policy":
        deployable = {key: value for key, value in checkpoint.items() if key != "learner"}
        deployable["exported_from"] = Path(checkpoint_path).name
        path = save_checkpoint(out / "policy.pt", deployable)
        return [{"uavs": uavs, "policy": str(path), "bytes": path.stat().st_size}]
    records = []
    for index in uavs:
        if fmt == "onnx":
            path = export_onnx(
                build_actor(checkpoint).member(index),
                checkpoint["obs_dim"],
                out / f"actor_uav{index}.onnx",
            )
            records.append({"uav": index, "onnx": str(path)})
        else:
            record = export_c(
                checkpoint,
                index,
                out,
                per_channel=quant == "per-channel",
                layout=layout,
                source=Path(checkpoint_path).name,
            )
            record.pop("layers")
            records.append(record)
    return records


def add_export_command(subparsers: argparse._SubParsersAction) -> None:
    """Register ``maup-mj export``."""
    parser = subparsers.add_parser(
        "export",
        help="export a trained actor to ONNX or to int8 C for a microcontroller",
        description=(__doc__ or "").split("\n\n")[0],
    )
    parser.add_argument(
        "--checkpoint", required=True, help="checkpoint written by maup-mj train or prune"
    )
    parser.add_argument(
        "--format", choices=FORMATS, default="c", help="output format (default %(default)s)"
    )
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument(
        "--quant",
        choices=QUANT_MODES,
        default="per-tensor",
        help="int8 weight scales for C (default %(default)s)",
    )
    parser.add_argument(
        "--layout",
        choices=LAYOUTS,
        default="dense",
        help="C weight storage: dense or compressed sparse rows for pruned actors (default %(default)s)",
    )
    parser.add_argument(
        "--uav", type=int, default=None, help="export only this UAV index (default: all UAVs)"
    )
    parser.set_defaults(func=_run_export)


def _run_export(args: argparse.Namespace) -> int:
    records = export_checkpoint(
        args.checkpoint, args.format, args.out, uav=args.uav, quant=args.quant, layout=args.layout
    )
    print(json.dumps(records, indent=2))
    return 0
