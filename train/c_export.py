"""Self-contained C99 for one UAV's actor (``maup-mj export --format c``).

``maup_u{k}_actor.h`` and ``maup_u{k}_actor.c`` for a microcontroller with a floating-point
unit: no malloc, no I/O, fixed-size static buffers, weights in flash as ``static const``.
Weights are int8 (:mod:`~maup_mj.train.quantisation`); biases and activations float32.
The ``csr`` layout stores pruned layers as compressed sparse rows (int8 values, uint8/uint16
column indices, row pointers), which pays off above roughly 50 % sparsity. The generated
API (prefix ``maup_u{k}_``):

* ``observation(own_xy_m, other_xy_m, slot, own_velocity_mps, obs)``: the observation
  normalisation of :mod:`maup_mj.task` from positions [m], the slot index and (MuJoCo
  policies) velocity [m/s], with the scenario constants of the checkpoint baked in;
* ``forward(obs, action)``: the actor;
* ``decode(action, &direction_rad, &distance_m)``: the action mapping of
  :mod:`maup_mj.actions`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from maup_mj.train.checkpoint import build_actor, checkpoint_config
from maup_mj.train.quantisation import QuantisedLayer, quantise_member
from maup_mj.train.size import index_bytes

from maup_mj import atomic  # atomic file output
from maup_mj.task import POSITION_OBS_LIMIT, VELOCITY_OBS_LIMIT

LAYOUTS = ("dense", "csr")
"""Weight storage of the generated C: dense int8 matrices or compressed sparse rows."""
_C_INT_TYPES = {1: "uint8_t", 2: "uint16_t", 4: "uint32_t"}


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

    Args:
        checkpoint: A loaded checkpoint.
        uav: Index of the UAV whose actor is written.
        out_dir: Output folder (created).
        per_channel: int8 scales per output row instead of per tensor.
        layout: "dense" or "csr" (:data:`LAYOUTS`).
        source: Name of the checkpoint, written into the header comment.

    Returns:
        ``uav``, ``header`` and ``source`` paths, ``weight_bytes`` (all static arrays of the
        layers) and the :class:`QuantisedLayer` list ``layers``.

    Raises:
        ValueError: bad UAV index or layout, or an observation field without C support.
    """
    if layout not in LAYOUTS:
        raise ValueError(f"layout = {layout!r}; expected one of {list(LAYOUTS)}")
    layers = quantise_member(build_actor(checkpoint).member(uav), per_channel)
    prefix = f"maup_u{uav}_"
    arrays, calls, weight_bytes = _network_code(prefix, layers, layout)
    values = {
        **_policy_values(checkpoint, uav, per_channel=per_channel, layout=layout, source=source),
        "weight_bytes": weight_bytes,
        "arrays": "\n".join(arrays),
        "dense_helper": C_DENSE_HELPER if layout == "dense" else "",
        "call1": calls[0],
        "call2": calls[1],
        "call3": calls[2],
    }
    out_dir.mkdir(parents=True, exist_ok=True)
    header_path = out_dir / values["header"]
    source_path = out_dir / f"{prefix}actor.c"
    atomic.write_text(header_path, C_HEADER.format(**values))
    atomic.write_text(source_path, C_SOURCE.format(**values))
    return {
        "uav": uav,
        "header": str(header_path),
        "source": str(source_path),
        "weight_bytes": weight_bytes,
        "layers": layers,
    }


def _network_code(
    prefix: str, layers: list[QuantisedLayer], layout: str
) -> tuple[list[str], list[str], int]:
    """(static arrays, call statements, bytes of the arrays) of the actor's layers, which
    run obs -> h1 -> h2 -> action."""
    buffers = ["obs", f"{prefix}h1", f"{prefix}h2", "action"]
    arrays, calls, weight_bytes = [], [], 0
    for index, layer in enumerate(layers):
        layer_arrays, call, size = _layer_code(prefix, index + 1, layer, layout)
        arrays.append(layer_arrays)
        weight_bytes += size
        calls.append(call % (buffers[index], buffers[index + 1]))
    return arrays, calls, weight_bytes


def _checked_obs_layout(checkpoint: dict[str, Any]) -> list[tuple[str, int]]:
    """The checkpoint's observation layout.

    Raises:
        ValueError: it does not add up to the checkpoint's ``obs_dim``.
    """
    obs_layout = [(str(n), int(s)) for n, s in (checkpoint.get("obs_layout") or [])]
    if sum(size for _, size in obs_layout) != checkpoint["obs_dim"]:
        raise ValueError(
            f"checkpoint obs_layout {obs_layout} does not add up to obs_dim = {checkpoint['obs_dim']}"
        )
    return obs_layout


def _policy_values(
    checkpoint: dict[str, Any], uav: int, *, per_channel: bool, layout: str, source: str
) -> dict[str, Any]:
    """The template values of :data:`C_HEADER` / :data:`C_SOURCE` that describe the policy
    (names, shapes, scenario constants, the observation code); the network's are added by
    :func:`export_c`."""
    config = checkpoint_config(checkpoint)
    scenario = {
        "area_side_m": config.scenario.area_side_m,
        "n_slots": config.scenario.n_slots,
        "speed_mps": config.scenario.speed_mps,
        "max_distance_m": config.scenario.max_distance_m,
    }
    obs_layout = _checked_obs_layout(checkpoint)
    prefix = f"maup_u{uav}_"
    macro = prefix.upper()
    return {
        "title": f"MAUP actor of UAV {uav}",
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
        "area": _c_float(scenario["area_side_m"]),
        "n_slots": scenario["n_slots"],
        "d_max": _c_float(scenario["max_distance_m"]),
        "speed": _c_float(scenario["speed_mps"]),
        "header": f"{prefix}actor.h",
        "observation": _observation_code(prefix, obs_layout, scenario),
    }
