"""The parameter protocol through the flight controller (sim.param_protocol): the paced list, read, set and refusals
with a reason (stream-rate parameters: test_flight_controller.py)."""

from __future__ import annotations

from sim.param_protocol import PARAM_LIST_BURST
from sim.params import ParamStore
from tests.sim.fc_bench import M, param_set


# --- parameters --------------------------------------------------------------------------------------------------
def test_param_list_is_streamed_in_paced_bursts_then_read_and_set(bench):
    bench.deliver(M.MAVLink_param_request_list_message(1, 1), link=1)
    assert len(bench.of_type("PARAM_VALUE")) == PARAM_LIST_BURST, "the first burst at once, not the whole table"
    bench.run(0.2)  # 0.2 s of wall too
    values = [m for link, m in bench.sent if m.get_type() == "PARAM_VALUE" and link == 1]
    assert [v.param_index for v in values] == list(range(len(bench.params))), "each once, in order, to the asker"
    assert all(v.param_count == len(bench.params) for v in values) and len(bench.of_type("PARAM_VALUE")) == len(values)
    bench.deliver(M.MAVLink_param_request_list_message(1, 1), link=1)
    bench.run(0.06)
    bench.deliver(M.MAVLink_param_request_list_message(1, 1), link=1)  # a GCS that asks again starts over
    mark = len(bench.sent)
    bench.run(0.2)
    assert [v.param_index for v in bench.of_type("PARAM_VALUE", mark)] == list(range(PARAM_LIST_BURST, len(values)))
    mark = len(bench.sent)
    bench.deliver(M.MAVLink_param_request_read_message(1, 1, b"WP_RADIUS", -1))
    (value,) = bench.of_type("PARAM_VALUE", mark)
    assert (value.param_id, value.param_value) == ("WP_RADIUS", 2.0)
    mark = len(bench.sent)
    param_set(bench, "WP_RADIUS", 3.5)
    (echo,) = bench.of_type("PARAM_VALUE", mark)
    assert echo.param_value == 3.5 and bench.sent[-1][0] is None, "accepted values are broadcast to every link"
    assert bench.fc.nav_params().wp_radius_m == 3.5
    assert ParamStore(bench.params.path)["WP_RADIUS"] == 3.5, "persisted"


def test_param_set_out_of_range_or_unknown_is_refused_with_a_reason(bench):
    mark = len(bench.sent)
    param_set(bench, "WP_RADIUS", 1000.0)
    (echo,) = bench.of_type("PARAM_VALUE", mark)
    assert echo.param_value == 2.0, "the unchanged value comes back"
    assert any("WP_RADIUS" in t and "range" in t for t in bench.texts(mark))
    mark = len(bench.sent)
    param_set(bench, "NO_SUCH_PARAM", 1.0)
    assert not bench.of_type("PARAM_VALUE", mark)
    assert any("unknown parameter 'NO_SUCH_PARAM'" in t for t in bench.texts(mark))
