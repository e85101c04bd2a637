"""The final table of dry-run/run: metrics with no data print as '-', never 'nan'."""

from umac_ctrl.config import default_config_path, load_config
from umac_ctrl.runtime.runcmd import table
from umac_ctrl.runtime.service import RunResult


def test_metrics_without_data_print_as_a_dash():
    # A 3-s run has no steady-state window (t_ss = 3 s): MASSE is NaN.
    joint = {"name": "left_slider_1", "rmse": 7.6e-4, "masse": float("nan"),
             "masse_ex_tank": None, "convergence_time": 0.078}
    result = RunResult("iftstsmc", "completed", True, False, joints=[joint])
    text = table(result, load_config(default_config_path()))
    row = next(line for line in text.splitlines() if line.startswith("left_slider_1"))
    assert row.split() == ["left_slider_1", "0.00076", "-", "-", "0.078"]
    assert "nan" not in text
