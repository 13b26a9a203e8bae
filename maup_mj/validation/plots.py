"""The PNG figures of the energy validation (E1-E5 and the surrogate), one function per file.

Each draws on :func:`maup_mj.reporting.new_figure` and saves with
:func:`maup_mj.reporting.save_figure`; energies in J, powers in W, speeds in m/s.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from maup_mj import reporting
from maup_mj.energy import propulsion_power_w
from maup_mj.validation.experiments import ValidationData
from maup_mj.validation.rows import Row, first_row, matching_rows


def plot_hover(data: ValidationData, path: Path) -> None:
    """E1: the 1 s mean shaft powers against P0 + Pi and ideal momentum theory."""
    rows = data.hover.rows
    summary = data.hover.summary
    fig, ax = reporting.new_figure(size_in=(6, 3))
    ax.plot(
        [r["t_end_s"] for r in rows],
        [r["power_w"] for r in rows],
        "o-",
        label="measured (1 s means)",
    )
    ax.axhline(float(summary["model_power_w"]), color="k", ls="--", label="P0 + Pi")
    ax.axhline(float(summary["ideal_power_w"]), color="grey", ls=":", label="ideal momentum theory")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("shaft power [W]")
    ax.set_title("E1 hover")
    ax.legend(fontsize=8)
    reporting.save_figure(fig, path)


def plot_level_flight(data: ValidationData, path: Path) -> None:
    """E2: power against eq. 4, its error, and tilt and thrust against the trim values."""
    rows = data.level.level_rows
    power = data.settings.power
    v = np.array([r["speed_mps"] for r in rows])
    fine = np.linspace(0.0, max(30.0, float(v.max())), 121)
    fig, axes = reporting.new_figure(1, 3, size_in=(12, 3.6))
    ax = axes[0]
    ax.plot(fine, propulsion_power_w(fine, power), "k-", label="eq. 4")
    ax.plot(
        v,
        [r["rotor_model_trim_power_w"] for r in rows],
        "s",
        mfc="none",
        label="rotor model at trim",
    )
    ax.plot(v, [r["measured_power_w"] for r in rows], "o", label="MuJoCo (steady)")
    ax.set_xlabel("speed V [m/s]")
    ax.set_ylabel("power [W]")
    ax.set_title("E2 level flight: power")
    ax.legend(fontsize=8)
    ax = axes[1]
    ax.plot(v, [r["error_pct"] for r in rows], "o-", label="vs eq. 4")
    ax.plot(
        v,
        [r["error_vs_trim_model_pct"] for r in rows],
        "s-",
        mfc="none",
        label="vs rotor model at trim",
    )
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("speed V [m/s]")
    ax.set_ylabel("power error [%]")
    ax.set_title("E2: error")
    ax.legend(fontsize=8)
    ax = axes[2]
    ax.plot(v, [r["trim_tilt_deg"] for r in rows], "k-", label="trim tilt atan(D/W)")
    ax.plot(v, [r["tilt_deg"] for r in rows], "o", label="measured tilt")
    ax.set_xlabel("speed V [m/s]")
    ax.set_ylabel("tilt [deg]")
    twin = ax.twinx()
    twin.plot(v, [r["trim_thrust_n"] for r in rows], "k--", label="trim thrust")
    twin.plot(
        v, [r["thrust_n"] for r in rows], "s", color="C3", mfc="none", label="measured thrust"
    )
    twin.set_ylabel("thrust [N]")
    ax.set_title("E2: tilt and thrust")
    lines = ax.get_legend_handles_labels()
    more = twin.get_legend_handles_labels()
    ax.legend(lines[0] + more[0], lines[1] + more[1], fontsize=7, loc="upper left")
    reporting.save_figure(fig, path)


def plot_slot_ratios(data: ValidationData, path: Path) -> None:
    """E3: measured over eq. 5 slot energy against the hop distance, one panel per a_max."""
    settings = data.settings
    accels = settings.hop_accels_mps2
    fig, axes = reporting.new_figure(1, len(accels), size_in=(5.5 * len(accels), 3.8))
    for ax, accel in zip(np.atleast_1d(axes), accels, strict=True):
        for k, v in enumerate(settings.hop_speeds_mps):
            cases = sorted(
                matching_rows(data.case_rows, speed_mps=v, max_accel_mps2=accel),
                key=lambda r: r["distance_m"],
            )
            d = [c["distance_m"] for c in cases]
            ratio = [c["ratio"] for c in cases]
            ax.plot(d, ratio, "-", color=f"C{k}", label=f"V = {v:g} m/s")
            done = [c["completed_fraction"] >= 1.0 for c in cases]
            ax.plot(
                [x for x, ok in zip(d, done, strict=True) if ok],
                [y for y, ok in zip(ratio, done, strict=True) if ok],
                "o",
                color=f"C{k}",
            )
            ax.plot(
                [x for x, ok in zip(d, done, strict=True) if not ok],
                [y for y, ok in zip(ratio, done, strict=True) if not ok],
                "x",
                color=f"C{k}",
                ms=8,
            )
        ax.axhline(1.0, color="k", lw=0.8)
        ax.set_xlabel("hop d [m]")
        ax.set_ylabel("physical / kinematic slot energy")
        ax.set_title(f"E3, a_max = {accel:g} m/s^2 (x: hop not completed)")
        ax.legend(fontsize=8)
    reporting.save_figure(fig, path)


def _stacked_bars(
    ax: Any,
    x: np.ndarray,
    width: float,
    cases: Sequence[Row],
    series: Sequence[tuple[str, str, str]],
    source: str,
    style: dict[str, Any],
) -> None:
    """One stack of bars per case at ``x``: each (column, label, colour) of ``series``."""
    bottom = np.zeros(len(cases))
    for name, label, color in series:
        values = np.array([c[name] for c in cases])
        ax.bar(x, values, width, bottom=bottom, color=color, label=f"{source} {label}", **style)
        bottom += values


def plot_decomposition(data: ValidationData, path: Path, speed: float, accel: float) -> None:
    """E3 at one speed [m/s] and a_max [m/s^2]: the measured and eq. 5 energy terms per hop."""
    cases = sorted(
        matching_rows(data.case_rows, speed_mps=speed, max_accel_mps2=accel),
        key=lambda r: r["distance_m"],
    )
    if not cases:
        return
    d = np.array([c["distance_m"] for c in cases])
    width = 0.38 * (d[1] - d[0] if d.size > 1 else 10.0)
    fig, ax = reporting.new_figure(size_in=(7, 4))
    measured = (
        ("profile_j", "profile", "C0"),
        ("induced_j", "induced", "C1"),
        ("axial_j", "axial", "C2"),
    )
    model = (
        ("kinematic_profile_j", "profile", "C0"),
        ("kinematic_induced_j", "induced", "C1"),
        ("kinematic_parasite_j", "parasite", "C2"),
    )
    _stacked_bars(ax, d - width / 2, width, cases, measured, "MuJoCo", {})
    _stacked_bars(ax, d + width / 2, width, cases, model, "eq. 5", {"alpha": 0.45, "hatch": "//"})
    ax.set_xlabel("hop d [m] (left: MuJoCo, right: kinematic)")
    ax.set_ylabel("slot energy [J]")
    ax.set_ylim(
        0.0, 1.15 * max(max(c["energy_j"] for c in cases), max(c["kinematic_j"] for c in cases))
    )
    ax.set_title(f"E3 decomposition, V = {speed:g} m/s, a_max = {accel:g} m/s^2")
    ax.legend(fontsize=7, ncol=2, loc="lower right")
    reporting.save_figure(fig, path)


def plot_hop_trace(data: ValidationData, path: Path) -> None:
    """E3: the power terms over one slot of each traced hop against eq. 5's step."""
    trace = data.hop_trace
    settings = data.settings
    power = settings.power
    v = settings.sensitivity_speed_mps
    distances = data.hop_trace_distances_m
    fig, axes = reporting.new_figure(1, len(distances), size_in=(11, 3.6))
    for i, (ax, d) in enumerate(zip(np.atleast_1d(axes), distances, strict=True)):
        t = trace.time_s - 0.5 * trace.control_period_s
        ax.plot(t, trace.shaft_w[:, i], "k-", label="shaft (MuJoCo)")
        ax.plot(t, trace.induced_w[:, i], "C1-", lw=1, label="induced")
        ax.plot(t, trace.profile_w[:, i], "C0-", lw=1, label="profile")
        ax.plot(t, trace.axial_w[:, i], "C2-", lw=1, label="axial")
        t_flight = min(d / v, settings.slot_s)
        kinematic = np.where(t < t_flight, float(propulsion_power_w(v, power)), power.hover_power_w)
        ax.plot(t, kinematic, "r--", label="eq. 5 (instant V)")
        ax.set_xlabel("time in slot [s]")
        ax.set_ylabel("power [W]")
        ax.set_title(
            f"{d:g} m hop at V = {v:g} m/s, a_max = {settings.sensitivity_accel_mps2:g} m/s^2"
        )
        ax.legend(fontsize=7, ncol=2)
    reporting.save_figure(fig, path)


def plot_continuous(data: ValidationData, path: Path, accel: float) -> None:
    """E4 continuous legs against the E3 rest-to-rest hops at a_max ``accel`` [m/s^2]."""
    settings = data.settings
    fig, ax = reporting.new_figure(size_in=(7, 4))
    for k, v in enumerate(settings.hop_speeds_mps):
        legs = sorted(
            matching_rows(data.level.leg_rows, speed_mps=v), key=lambda r: r["distance_m"]
        )
        if legs:
            ax.plot(
                [r["distance_m"] for r in legs],
                [r["slot_equivalent_ratio"] for r in legs],
                "o-",
                color=f"C{k}",
                label=f"E4 continuous, V = {v:g}",
            )
        cases = sorted(
            matching_rows(data.case_rows, speed_mps=v, max_accel_mps2=accel),
            key=lambda r: r["distance_m"],
        )
        cases = [c for c in cases if c["distance_m"] > 0]
        if cases:
            ax.plot(
                [c["distance_m"] for c in cases],
                [c["ratio"] for c in cases],
                "s--",
                color=f"C{k}",
                mfc="none",
                label=f"E3 rest-to-rest, V = {v:g}",
            )
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_xlabel("distance per slot d [m]")
    ax.set_ylabel("physical / kinematic slot energy")
    ax.set_title(f"E4 continuous flight vs E3 stops (a_max = {accel:g} m/s^2)")
    ax.legend(fontsize=6, ncol=2)
    reporting.save_figure(fig, path)


def plot_sensitivity(data: ValidationData, path: Path) -> None:
    """E5: slot energy of every variant and hop distance (nothing without E5 cases)."""
    cases = data.sensitivity_cases
    if not cases:
        return
    names = list(dict.fromkeys(c["variant"] for c in cases))
    distances = sorted({c["distance_m"] for c in cases})
    fig, ax = reporting.new_figure(size_in=(9, 3.8))
    width = 0.8 / len(distances)
    x = np.arange(len(names))
    for j, d in enumerate(distances):
        values = []
        for name in names:
            row = first_row(cases, variant=name, distance_m=d)
            values.append(row["energy_j"] if row else np.nan)
        ax.bar(x + (j - (len(distances) - 1) / 2) * width, values, width, label=f"d = {d:g} m")
    ax.set_xticks(x, names, rotation=30, ha="right", fontsize=8)
    ax.set_ylabel("slot energy [J]")
    low = min(c["energy_j"] for c in cases)
    ax.set_ylim(0.9 * low, 1.05 * max(c["energy_j"] for c in cases))
    ax.set_title(f"E5 sensitivity, V = {data.settings.sensitivity_speed_mps:g} m/s")
    ax.legend(fontsize=8)
    reporting.save_figure(fig, path)


def plot_surrogate(rows: Sequence[Row], path: Path) -> None:
    """Eq. 5 and the calibrated surrogate against the measured energy, one panel per a_max."""
    accels = sorted({float(r["max_accel_mps2"]) for r in rows})
    fig, axes = reporting.new_figure(1, len(accels), size_in=(5 * len(accels), 4))
    for ax, accel in zip(np.atleast_1d(axes), accels, strict=True):
        chosen = [
            r for r in rows if float(r["max_accel_mps2"]) == accel and float(r["distance_m"]) > 0
        ]
        measured = np.array([r["measured_j"] for r in chosen])
        held = np.array([r["split"] == "heldout" for r in chosen])
        for model, marker, color in (("kinematic", "s", "C3"), ("calibrated", "o", "C0")):
            predicted = np.array([r[f"{model}_j"] for r in chosen])
            ax.plot(
                measured[~held],
                predicted[~held],
                marker,
                color=color,
                mfc="none",
                label=f"{model} (fit cases)",
            )
            ax.plot(
                measured[held], predicted[held], marker, color=color, label=f"{model} (held out)"
            )
        every = np.concatenate(
            [measured, *[[r[f"{m}_j"] for r in chosen] for m in ("kinematic", "calibrated")]]
        )
        lo, hi = every.min() * 0.98, every.max() * 1.02
        ax.plot([lo, hi], [lo, hi], "k-", lw=0.8)
        ax.set_xlabel("MuJoCo slot energy [J]")
        ax.set_ylabel("model slot energy [J]")
        ax.set_title(f"surrogate, a_max = {accel:g} m/s^2")
        ax.legend(fontsize=7)
    reporting.save_figure(fig, path)
