"""`wmr-drive sim`'s Zenoh settings for publishing sim.pose_fixes toward the daemon (cli/sim_fixes.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from wmr_drive.cli.sim_fixes import sim_peer_overrides, zenoh_fix_publishing
from wmr_drive.config import ConfigError, load

SIM_HUB = Path(__file__).resolve().parents[2] / "config" / "sim-hub.yaml"


def test_the_simulator_connects_where_the_daemon_listens_and_listens_nowhere() -> None:
    o = sim_peer_overrides(["tcp/127.0.0.1:7447"])
    assert o == {"mode": "peer", "connect/endpoints": ["tcp/127.0.0.1:7447"], "listen/endpoints": [],
                 "scouting/multicast/enabled": False}


@pytest.mark.parametrize("bad", [[], None, "tcp/127.0.0.1:7447", {"peer": ["tcp/127.0.0.1:7447"]}, [7447]])
def test_without_a_list_of_listen_endpoints_it_is_a_config_error(bad: object) -> None:
    with pytest.raises(ConfigError, match="listen/endpoints"):
        sim_peer_overrides(bad)


def test_nothing_to_publish_without_fixes_or_without_telemetry() -> None:
    assert zenoh_fix_publishing(load(SIM_HUB)) is None
    assert zenoh_fix_publishing(load(SIM_HUB, ["sim.pose_fixes={rate_hz: 5}", "telemetry.enabled=false"])) is None
    assert zenoh_fix_publishing(load(SIM_HUB, ["sim.pose_fixes={rate_hz: 5}"])) is not None
