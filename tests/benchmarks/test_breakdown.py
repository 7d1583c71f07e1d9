"""benchmarks.breakdown accounts for every tick's time (a tiny run; no speed is asserted)."""

from __future__ import annotations

import pytest

from benchmarks import breakdown
from mbc_plant import plant_node, ros_publish
from mbc_plant import rig_topics as rt

pytestmark = [pytest.mark.ros]


def test_the_breakdown_adds_up_and_names_every_node() -> None:
    res = breakdown.run(trials=1)  # a private graph, like the sweep's
    assert res["trials"] == 1 and res["ticks"] == 4001
    parts = res["publish_us_per_tick"] + res["callbacks_us_per_tick"] + res["rest_us_per_tick"]
    assert parts == pytest.approx(res["us_per_tick"])
    assert sum(c["us_per_tick"] for c in res["callbacks"].values()) == pytest.approx(
        res["callbacks_us_per_tick"])
    for key in (f"{rt.PLANT} {rt.SPEED_COMMAND}", f"{rt.GLINK} {rt.SENSOR_TRUTH}",
                f"{rt.ANALYZER} {rt.GLINK_IMU}", f"{rt.SERVER} {rt.ANALYZER_PROGRESS}"):
        assert res["callbacks"][key]["calls"] >= 1, key
    # every message is timed, those published through held handles too: per tick a clock,
    # command, reference, joint state and truth, per sample (617 of 1000 ticks) three more
    assert res["publishes"] >= 5 * res["ticks"] + 3 * (617 * (res["ticks"] - 1) // 1000)
    # the wrappers are removed again: a later graph in this process is not timed
    from mbc_profiles.sweep.runner import GraphRunner
    assert GraphRunner.__init__.__name__ == "__init__"
    assert plant_node.raw_publishers is ros_publish.raw_publishers
    assert "plant" in breakdown.render(res)
