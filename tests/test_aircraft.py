"""Tables 1-4 as data, and the ISA atmosphere."""

import dataclasses
import math

import numpy as np
import pytest

from envs.aircraft import (
    CHAKA50,
    CRUISE,
    PAPER_MODES,
    PAPER_TRIM,
    PHASES,
    TAKEOFF,
    get_derivatives,
)
from envs.atmosphere import isa_density_kgpm3, isa_density_scalar, isa_temperature_k


def test_table1_values_and_missing_alpha_dot_terms():
    assert (CRUISE.CLa, CRUISE.Cma, CRUISE.Cmde, CRUISE.CDde) == (14.88, -11.84, -5.98, 0.157)
    assert (TAKEOFF.CL0, TAKEOFF.Cmq, TAKEOFF.CLu, TAKEOFF.CDa) == (0.3203, -40.25, 0.0, 0.95)
    for d in (CRUISE, TAKEOFF):
        assert d.CLadot == d.CDadot == d.Cmadot == 0.0
        assert d.CDq == 0.0
        assert d.Cmde < 0.0 and d.Cma < 0.0  # statically stable, TE-down elevator pitches down


def test_table3_and_reference_tables():
    assert CHAKA50.wing_area_m2 == 43.42 and CHAKA50.mac_m == 1.216
    assert CHAKA50.mass_kg == 18418.27 and CHAKA50.iyy_kgm2 == 4914073.496
    assert PAPER_TRIM == {"thrust_n": 21433.02, "alpha_deg": 0.39, "delta_e_deg": -2.28}
    assert PAPER_MODES["short_period"] == complex(-0.8, 0.61)


def test_data_is_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        CRUISE.CLa = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        CHAKA50.mass_kg = 1.0


def test_get_derivatives():
    assert get_derivatives("cruise") is CRUISE and get_derivatives("takeoff") is TAKEOFF
    with pytest.raises(ValueError, match="cruise.*takeoff"):
        get_derivatives("landing")
    assert set(PHASES) == {"cruise", "takeoff"}


def test_isa_reference_values():
    # ISA tables: sea level 1.225 kg/m^3, 288.15 K; 5 km 0.73612; 11 km 0.36392, 216.65 K;
    # 15 km geopotential (isothermal layer) 0.19367.
    assert isa_density_kgpm3(0.0) == pytest.approx(1.225, abs=1e-12)
    assert isa_temperature_k(0.0) == pytest.approx(288.15)
    assert isa_density_kgpm3(5000.0) == pytest.approx(0.73612, abs=2e-5)
    assert isa_density_kgpm3(11000.0) == pytest.approx(0.36392, abs=2e-5)
    assert isa_temperature_k(11000.0) == pytest.approx(216.65)
    assert isa_temperature_k(15000.0) == pytest.approx(216.65)
    assert isa_density_kgpm3(15000.0) == pytest.approx(0.19367, abs=5e-5)


def test_isa_floats_and_arrays_agree():
    h = np.array([[0.0, 1000.0], [4100.0, 11000.0]])
    rho = isa_density_kgpm3(h)
    assert isinstance(rho, np.ndarray) and rho.shape == h.shape
    assert isinstance(isa_density_kgpm3(4100.0), float)
    for hi, ri in zip(h.ravel(), rho.ravel(), strict=True):
        assert isa_density_scalar(float(hi)) == pytest.approx(ri, rel=1e-14)
    # hydrostatic + ideal gas: d(rho)/dh = -rho (g / (R T) + dT/dh / T), checked numerically
    hh, dh = 3000.0, 0.5
    slope = (isa_density_kgpm3(hh + dh) - isa_density_kgpm3(hh - dh)) / (2 * dh)
    t = isa_temperature_k(hh)
    expected = -isa_density_kgpm3(hh) * (9.80665 / (287.05287 * t) - 0.0065 / t)
    assert slope == pytest.approx(expected, rel=1e-6)
    # continuous at the tropopause, finite far above it
    assert isa_density_kgpm3(11000.0 - 1e-6) == pytest.approx(isa_density_kgpm3(11000.0 + 1e-6))
    assert math.isfinite(isa_density_kgpm3(60000.0)) and isa_density_kgpm3(60000.0) > 0.0
