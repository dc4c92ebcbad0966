"""Long runs of the bridge (``make test-all`` only): Experiment II across two processes in
real time, beside the one-process run, and the link's delay and drop cases.

The tolerances come from the link: the station applies each command a few to tens of
milliseconds later than the one-process loop does (the latency is printed), so the run
differs from the one-process one by what that delay does to a 60 s tracking run.
"""

import pytest

from mmvs_drake.bridge.link_faults import BOUND_PX, run_case
from mmvs_drake.experiments.run import RunSpec, run_scenario

pytestmark = pytest.mark.long


def test_experiment2_across_two_processes_meets_the_bound_beside_one_process(tmp_path):
    two = run_case("nominal", ["experiment2"], tmp_path / "nominal", realtime_factor=1.0)
    one = run_scenario(RunSpec("experiment2").load(), None, figures=False, replay=False).metrics
    print(f"two processes: {two}")
    print(
        f"one process: final {one['final_max_abs_feature_error_px']:.4f} px, "
        f"clearance {one['min_obstacle_clearance_m']:.4f} m"
    )
    assert two["safe"] and two["final_max_abs_feature_error_px"] <= BOUND_PX
    assert abs(two["final_max_abs_feature_error_px"] - one["final_max_abs_feature_error_px"]) < 1.0
    assert abs(two["min_obstacle_clearance_m"] - one["min_obstacle_clearance_m"]) < 0.02
    assert two["camera_to_command_ms"]["count"] > 1000


@pytest.mark.parametrize("case", ["delay", "drop"])
def test_a_delayed_or_lossy_link_ends_safe(case, tmp_path):
    result = run_case(case, ["experiment2", "--plant", "reduced"], tmp_path / case, 2.0)
    print(result)
    assert result["safe"], result["verdict"]
    assert result["min_obstacle_clearance_m"] > 0.2
