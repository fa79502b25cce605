"""The paper's Eq. 13 and 14 against its own Table 6 and its stated optimum."""

import pytest

from shovel_env.regression import PAPER_OPTIMUM, TABLE6, peak_bending_Nm, peak_torque_Nm


@pytest.mark.parametrize("run", TABLE6, ids=[f"run{i + 1}" for i in range(len(TABLE6))])
def test_equations_reproduce_table6(run: tuple) -> None:
    v, n, crank, knife, shape, t_max, m_max = run
    # 1.5 %: 7 coefficients for 8 runs leave one residual; the worst run (2, bending)
    # is 1.06 % off with the coefficients as printed.
    assert peak_torque_Nm(v, n, crank, knife, shape) == pytest.approx(t_max, rel=0.015)
    assert peak_bending_Nm(v, n, crank, knife, shape) == pytest.approx(m_max, rel=0.015)


def test_optimum_values_are_the_equations_own() -> None:
    """FACTS.md check: at the optimum the equations extrapolate to negative loads."""
    assert peak_torque_Nm(**PAPER_OPTIMUM) == pytest.approx(-20.75, abs=0.01)
    assert peak_bending_Nm(**PAPER_OPTIMUM) == pytest.approx(-3.14, abs=0.01)


def test_unknown_shape_raises() -> None:
    with pytest.raises(ValueError, match="shovel_shape"):
        peak_torque_Nm(0.3, 100, 155, 185, "spade")
