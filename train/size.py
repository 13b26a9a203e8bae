"""Tiny MAUP model sizes: ``maup-mj size``, and the storage formulas pruning reports.

For each hidden width H of Table II (128 / 64 / 32 / 16) this computes, for one UAV's actor
(the network that flies): parameters, multiply-accumulates per decision, bytes as float32
and as int8 (symmetric weights, float32 biases and scales), and ratios to H = 16, beside
the paper's Table II ratios (11.89 / 3.79 / 1.63 / 1).

The paper does not say what "model size" measured. Pure parameter counts of two-layer MLPs
grow almost as H^2 (a ratio of ~40 between 128 and 16 for the actor), far above 11.89, so
the paper's numbers must include a large constant. :func:`size_candidates` computes the
plausible measures (actor or actor + critic, parameters or file bytes with the container
overhead of ``torch.save``, ...), and :func:`fit_quadratic_with_overhead` fits
``size = k (H^2 + a H + c)`` to the paper's ratios themselves, which recovers the linear
coefficient a and overhead c the paper's measurement implies.
"""

from __future__ import annotations

import argparse
import io
import json
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from maup_mj.train.networks import PAPER_HIDDEN_WIDTHS, Actor, Critic

from maup_mj.params import MAUPConfig
from maup_mj.task import BACKEND_NAMES, BatchedMAUPEnv

PAPER_SIZE_RATIOS = {128: 11.89, 64: 3.79, 32: 1.63, 16: 1.0}
"""Table II of the paper: model size relative to the 16-neuron model."""
FLOAT32_BYTES = 4
INT8_BYTES = 1


# --------------------------------------------------------------------- per-layer storage
def index_bytes(count: int) -> int:
    """Bytes of the smallest unsigned integer type that holds indices 0..count-1 (and
    ``count`` itself, for row pointers)."""
    if count <= 0xFF:
        return 1
    if count <= 0xFFFF:
        return 2
    return 4


def layer_bytes(weight: np.ndarray, fmt: str, per_channel: bool = False) -> int:
    """Storage of one affine layer with weight (out, in) and a float32 bias [bytes].

    Args:
        weight: The weight matrix (zeros count as pruned for "csr").
        fmt: "float32" (dense float), "int8" (dense int8 + float32 scales) or "csr"
            (compressed sparse rows: int8 nonzeros, column indices of the smallest unsigned
            type that fits ``in``, row pointers of the smallest type that fits the
            nonzero count, float32 scales).
        per_channel: One int8 scale per output row instead of one per tensor.
    """
    out_features, in_features = weight.shape
    bias = FLOAT32_BYTES * out_features
    if fmt == "float32":
        return FLOAT32_BYTES * weight.size + bias
    scales = FLOAT32_BYTES * (out_features if per_channel else 1)
    if fmt == "int8":
        return INT8_BYTES * weight.size + bias + scales
    if fmt == "csr":
        nonzeros = int(np.count_nonzero(weight))
        values = INT8_BYTES * nonzeros
        columns = index_bytes(in_features - 1) * nonzeros
        row_pointers = index_bytes(nonzeros) * (out_features + 1)
        return values + columns + row_pointers + bias + scales
    raise ValueError(f"unknown storage format {fmt!r}; expected 'float32', 'int8' or 'csr'")


def network_bytes(weights: Sequence[np.ndarray], fmt: str, per_channel: bool = False) -> int:
    """Sum of :func:`layer_bytes` over a network's layers [bytes]."""
    return sum(layer_bytes(np.asarray(w), fmt, per_channel) for w in weights)


# --------------------------------------------------------------------- one width
def mlp_shapes(input_dim: int, hidden: int, output_dim: int) -> list[tuple[int, int]]:
    """(in, out) of the three affine layers of a two-hidden-layer MLP."""
    return [(input_dim, hidden), (hidden, hidden), (hidden, output_dim)]


def mlp_parameters(shapes: Sequence[tuple[int, int]]) -> int:
    """Weights plus biases."""
    return sum((n_in + 1) * n_out for n_in, n_out in shapes)


def mlp_macs(shapes: Sequence[tuple[int, int]]) -> int:
    """Multiply-accumulates of one forward pass (one decision)."""
    return sum(n_in * n_out for n_in, n_out in shapes)


def torch_file_bytes(module: torch.nn.Module) -> int:
    """Size of ``torch.save(module.state_dict())`` (zip container with pickled metadata)."""
    buffer = io.BytesIO()
    torch.save(module.state_dict(), buffer)
    return buffer.getbuffer().nbytes


def width_report(
    hidden: int, obs_dim: int, state_dim: int, action_dim: int, n_uavs: int
) -> dict[str, Any]:
    """Sizes of one UAV's actor (and, for comparison, critic) at hidden width H."""
    actor_shapes = mlp_shapes(obs_dim, hidden, action_dim)
    critic_shapes = mlp_shapes(state_dim + n_uavs * action_dim, hidden, 1)
    weights = [np.ones((n_out, n_in)) for n_in, n_out in actor_shapes]
    critic_weights = [np.ones((n_out, n_in)) for n_in, n_out in critic_shapes]
    actor_params = mlp_parameters(actor_shapes)
    critic_params = mlp_parameters(critic_shapes)
    torch.manual_seed(0)
    actor = Actor(1, obs_dim, action_dim, hidden).member(0)
    critic = Critic(1, state_dim + n_uavs * action_dim, hidden)
    actor_file = torch_file_bytes(actor)
    critic_file = torch_file_bytes(critic)
    container = (
        actor_file
        - network_bytes(weights, "float32")
        + critic_file
        - network_bytes(critic_weights, "float32")
    )
    return {
        "hidden": hidden,
        "parameters": actor_params,
        "macs": mlp_macs(actor_shapes),
        "bytes_float32": network_bytes(weights, "float32"),
        "bytes_int8": network_bytes(weights, "int8"),
        "bytes_int8_per_channel": network_bytes(weights, "int8", per_channel=True),
        "critic_parameters": critic_params,
        "critic_bytes_int8": network_bytes(critic_weights, "int8"),
        "actor_file_bytes": actor_file,
        "actor_critic_file_bytes": actor_file + critic_file,
        "container_overhead_bytes": container,
    }


# --------------------------------------------------------------------- the paper's ratios
def size_candidates(reports: Sequence[dict[str, Any]], n_uavs: int) -> dict[str, dict[int, float]]:
    """Sizes per width under each candidate definition of the paper's "model size"."""

    def by_width(value: Any) -> dict[int, float]:
        return {r["hidden"]: float(value(r)) for r in reports}

    return {
        "actor parameters": by_width(lambda r: r["parameters"]),
        "actor MACs": by_width(lambda r: r["macs"]),
        "actor int8 bytes": by_width(lambda r: r["bytes_int8"]),
        "actor + critic parameters": by_width(lambda r: r["parameters"] + r["critic_parameters"]),
        "actor file (torch.save)": by_width(lambda r: r["actor_file_bytes"]),
        "actor + critic files (torch.save)": by_width(lambda r: r["actor_critic_file_bytes"]),
        f"all {n_uavs} UAVs' actor + critic files": by_width(
            lambda r: n_uavs * r["actor_critic_file_bytes"]
        ),
        "actor + critic int8 bytes": by_width(lambda r: r["bytes_int8"] + r["critic_bytes_int8"]),
        "actor + critic int8 in torch.save containers": by_width(
            lambda r: r["bytes_int8"] + r["critic_bytes_int8"] + r["container_overhead_bytes"]
        ),
        "hidden width H (linear)": by_width(lambda r: r["hidden"]),
    }


def ratios_to_smallest(sizes: dict[int, float]) -> dict[int, float]:
    """Sizes divided by the size of the smallest width."""
    smallest = sizes[min(sizes)]
    return {width: value / smallest for width, value in sizes.items()}


def log_ratio_error(ratios: dict[int, float]) -> float:
    """RMS of log(ratio / paper ratio) over the widths 128, 64, 32."""
    errors = [np.log(ratios[w] / PAPER_SIZE_RATIOS[w]) for w in (128, 64, 32) if w in ratios]
    return float(np.sqrt(np.mean(np.square(errors))))


def fit_quadratic_with_overhead() -> dict[str, float]:
    """Solve size(H) proportional to H^2 + a H + c for the paper's three ratios.

    The ratios r_H = size(H) / size(16) give r_H (256 + 16 a + c) = H^2 + a H + c, linear in
    (a, c); least squares over H = 128, 64, 32 (three equations, two unknowns). For a
    two-hidden-layer MLP, a is about (input + output + 2) (one network) and c the constant
    overhead (file header, metadata) in units of parameters; the residual shows how well
    this family explains the table.
    """
    rows, rhs = [], []
    for width in (128, 64, 32):
        r = PAPER_SIZE_RATIOS[width]
        rows.append([width - 16 * r, 1.0 - r])
        rhs.append(256 * r - width * width)
    (a, c), *_ = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)

    def size(h: float) -> float:
        return h * h + a * h + c

    predicted = {w: size(w) / size(16) for w in (128, 64, 32)}
    return {
        "linear_coefficient_a": float(a),
        "overhead_c_parameters": float(c),
        "overhead_c_float32_bytes": float(4 * c),
        **{f"ratio_{w}": predicted[w] for w in predicted},
        "log_rms_error": log_ratio_error({**predicted, 16: 1.0}),
    }


def size_table(
    obs_dim: int,
    state_dim: int,
    action_dim: int,
    n_uavs: int,
    widths: Sequence[int] = PAPER_HIDDEN_WIDTHS,
) -> dict[str, Any]:
    """Everything ``maup-mj size`` prints, as a dict."""
    if 16 not in widths:
        raise ValueError(f"widths {list(widths)} must include 16 (the reference of the ratios)")
    reports = [width_report(h, obs_dim, state_dim, action_dim, n_uavs) for h in widths]
    reference = next(r for r in reports if r["hidden"] == 16)
    for r in reports:
        for key in ("parameters", "macs", "bytes_float32", "bytes_int8"):
            r[f"{key}_ratio"] = r[key] / reference[key]
        r["paper_ratio"] = PAPER_SIZE_RATIOS.get(r["hidden"])
    candidates = {}
    for name, sizes in size_candidates(reports, n_uavs).items():
        ratios = ratios_to_smallest(sizes)
        candidates[name] = {"ratios": ratios, "log_rms_error": log_ratio_error(ratios)}
    best = min(candidates, key=lambda name: candidates[name]["log_rms_error"])
    return {
        "dims": {
            "obs_dim": obs_dim,
            "state_dim": state_dim,
            "action_dim": action_dim,
            "n_uavs": n_uavs,
        },
        "widths": reports,
        "candidates": candidates,
        "best_candidate": best,
        "fit": fit_quadratic_with_overhead(),
    }


def format_size_table(table: dict[str, Any]) -> str:
    """Human-readable rendering of :func:`size_table`."""
    lines = []
    dims = table["dims"]
    lines.append(
        f"One UAV's actor: obs {dims['obs_dim']} -> H -> H -> {dims['action_dim']} "
        f"(M = {dims['n_uavs']}; critic input {dims['state_dim'] + dims['n_uavs'] * dims['action_dim']})"
    )
    header = f"{'H':>5}{'params':>9}{'MACs':>9}{'float32 B':>11}{'int8 B':>9}{'params x':>10}{'MACs x':>8}{'f32 x':>8}{'int8 x':>8}{'paper x':>9}"
    lines += [header, "-" * len(header)]
    for r in table["widths"]:
        paper = f"{r['paper_ratio']:.2f}" if r["paper_ratio"] else "-"
        lines.append(
            f"{r['hidden']:>5}{r['parameters']:>9}{r['macs']:>9}{r['bytes_float32']:>11}{r['bytes_int8']:>9}"
            f"{r['parameters_ratio']:>10.2f}{r['macs_ratio']:>8.2f}{r['bytes_float32_ratio']:>8.2f}"
            f"{r['bytes_int8_ratio']:>8.2f}{paper:>9}"
        )
    lines.append("")
    lines.append("What could the paper's ratios (11.89 / 3.79 / 1.63 / 1) have measured?")
    for name, c in sorted(table["candidates"].items(), key=lambda item: item[1]["log_rms_error"]):
        ratios = " / ".join(f"{c['ratios'][w]:.2f}" for w in sorted(c["ratios"], reverse=True))
        lines.append(f"  {name:<46} {ratios:<28} log-RMS error {c['log_rms_error']:.3f}")
    fit = table["fit"]
    lines.append(f"Best match among these: {table['best_candidate']}.")
    lines.append(
        "Fit of size ~ H^2 + a H + c to the paper's ratios: "
        f"a = {fit['linear_coefficient_a']:.1f}, c = {fit['overhead_c_parameters']:.0f} parameters "
        f"(= {fit['overhead_c_float32_bytes'] / 1024:.1f} KiB as float32), "
        f"ratios {fit['ratio_128']:.2f} / {fit['ratio_64']:.2f} / {fit['ratio_32']:.2f}, "
        f"log-RMS error {fit['log_rms_error']:.3f}"
    )
    small = next(r for r in table["widths"] if r["hidden"] == 16)
    lines.append(
        "Reading: parameter or MAC counts (ratio ~42 at H = 128) cannot give 11.89; the table is "
        "what a file of float32 weights of one two-hidden-layer network with a fixed container "
        f"overhead of ~{fit['overhead_c_float32_bytes'] / 1024:.1f} KiB gives (for comparison, "
        f"torch.save adds {small['actor_file_bytes'] - small['bytes_float32']} B to the 16-wide actor here), "
        "i.e. most likely saved-model file sizes."
    )
    return "\n".join(lines)


# --------------------------------------------------------------------- command line
def add_size_command(subparsers: argparse._SubParsersAction) -> None:
    """Register ``maup-mj size``."""
    parser = subparsers.add_parser(
        "size",
        help="Tiny MAUP model sizes (parameters, MACs, bytes) vs the paper's Table II",
        description=(__doc__ or "").split("\n\n")[0],
    )
    parser.add_argument(
        "--uavs", type=int, default=None, help="number of UAVs M (default: the scenario default)"
    )
    parser.add_argument(
        "--backend",
        choices=list(BACKEND_NAMES),
        default="kinematic",
        help="backend whose observation size is used (default %(default)s)",
    )
    parser.add_argument(
        "--json", action="store_true", help="print one JSON object instead of a table"
    )
    parser.set_defaults(func=_run_size)


def _run_size(args: argparse.Namespace) -> int:
    config = MAUPConfig()
    if args.uavs is not None:
        config = config.with_scenario(n_uavs=args.uavs)
    env = BatchedMAUPEnv(config, n_worlds=1, backend=args.backend)
    table = size_table(env.obs_dim, env.state_dim, env.action_dim, env.n_uavs)
    env.close()
    print(json.dumps(table, indent=2) if args.json else format_size_table(table))
    return 0
