"""The physics bound: the best stationary policy measured on the MuJoCo stack, and its oracle."""

from __future__ import annotations

import pytest

from maup_mj.evaluation import evaluate
from maup_mj.params import MAUPConfig
from maup_mj.physics_bound import physics_bound_j, slot_energy_curve
from maup_mj.registry import load_policy

SHORT = MAUPConfig().with_scenario(n_slots=6)


def test_curve_starts_at_the_hover_slot_energy() -> None:
    curve = slot_energy_curve(SHORT, "bemt", "stop")
    assert curve.distances_m[0] == 0.0 and curve.distances_m[-1] == pytest.approx(40.0)
    assert curve.rest_j[0] == pytest.approx(curve.steady_j[0], rel=1e-3)  # hovering is steady
    # At V = 20 m/s in stop mode hovering in place is the cheapest stationary policy (as in
    # the paper's closed form, docs/paper-model.md): d* = 0 and its steady slot energy, no
    # entry of either curve below it.
    d_star, energy = curve.best
    assert d_star == 0.0 and energy == curve.steady_j[0]
    assert all(energy <= other for other in (*curve.rest_j, *curve.steady_j))
    assert physics_bound_j(SHORT) == pytest.approx(2 * 6 * energy)


def test_through_mode_at_10_mps_beats_hovering_on_physics() -> None:
    """Cruising 40 m per slot (10 m/s, near the vehicle's best-endurance speed) costs less
    than hovering, as the level-flight rung of the ladder measures."""
    curve = slot_energy_curve(SHORT.with_scenario(speed_mps=10.0), "bemt", "through")
    d_star, energy = curve.best
    assert d_star == pytest.approx(40.0)
    assert energy < 0.9 * curve.rest_j[0]


@pytest.mark.parametrize("mode", ["stop", "through"])
def test_physics_oracle_flies_its_bound(mode: str) -> None:
    config = SHORT.with_scenario(speed_mps=10.0)
    policy = load_policy("physics-oracle", config)
    kwargs = {"rotor_model": "bemt", "waypoint_mode": mode}
    result = evaluate(policy, config, "mujoco", 1, 0, backend_kwargs=kwargs)
    assert result["out_of_area"] == 0
    # The bound is optimistic by the first slot (from rest) and the turns at the boundary
    # (one 90 deg turn in these 6 slots costs about one extra hover slot).
    curve = slot_energy_curve(config, "bemt", mode)
    d_star, steady = curve.best
    first = curve.rest_j[curve.distances_m.index(d_star)]
    turns = 0.0 if d_star == 0.0 else curve.rest_j[0]
    excess = (first - steady + turns) / (config.scenario.n_slots * steady)
    assert 1.0 - 1e-3 <= result["physics_ratio"] < (1.0 + excess) * 1.03
    assert result["physics_bound_j"] == pytest.approx(physics_bound_j(config, "bemt", mode))


def test_cached_curves_are_keyed_on_every_file_the_physics_reads() -> None:
    """The on-disk curve cache must miss after an edit of the kernels' compile options, the
    mixer's k_m source, the airframe drag and physics constants (params.py), the vehicle's
    data files or any physics module."""
    from pathlib import Path

    import maup_mj
    from maup_mj.physics_bound import physics_sources

    sources = physics_sources()
    data = Path(maup_mj.__file__).parent / "data"
    names = {path.name for path in sources}
    expected = {"numba_cache.py", "propulsion.py", "params.py", "bemt_step.py", "cascade.py"}
    assert expected | {"governor.py"} <= names
    vehicle_data = {"propeller_apc_16x8e.json", "motor_tmotor_mn4014_kv400.json"}
    assert {data / name for name in vehicle_data} <= set(sources)
    assert all(path.is_file() for path in sources)
