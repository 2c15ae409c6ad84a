"""The ODrive keys of the config: firmware, version_request, current_limit_a, the 0.6 watchdog; and the sim's."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import pytest

from wmr_drive.backends import backend_for
from wmr_drive.config import ConfigError, from_mapping, load

REPO = Path(__file__).resolve().parents[2]


def drives(**left: Any) -> dict[str, Any]:
    return {"drives": {"right": {"type": "odrive", "node_id": 1}, "left": {"type": "odrive", "node_id": 2, **left}}}


def test_firmware_defaults_to_auto_with_rtr_requests_and_10_a() -> None:
    d = from_mapping(drives()).drives.left
    assert (d.firmware, d.version_request, d.current_limit_a, d.watchdog_timeout_s, d.flat_endpoints) == (  # type: ignore[union-attr]
        "auto", "rtr", 10.0, None, None)


@pytest.mark.parametrize(("left", "message"), [
    ({"firmware": 0.6}, "drives.left.firmware: Expected `str`, got `float`"),  # unquoted YAML 0.6
    ({"firmware": "0.7"}, "drives.left.firmware: Invalid enum value '0.7'"),
    ({"version_request": "poll"}, "drives.left.version_request: Invalid enum value 'poll'"),
    ({"watchdog_timeout_s": 0.2}, "drives.left.watchdog_timeout_s: needs drives.left.flat_endpoints"),
    ({"watchdog_timeout_s": 0.2, "flat_endpoints": "x.json", "firmware": "0.5"},
     "drives.left.watchdog_timeout_s: needs firmware \"0.6\" or \"auto\""),
    ({"watchdog_timeout_s": 0.01, "flat_endpoints": "x.json"},
     "drives.left.watchdog_timeout_s: Expected `float` >= 0.02"),
])
def test_bad_odrive_settings_are_refused_naming_the_key(left: dict[str, Any], message: str) -> None:
    with pytest.raises(ConfigError, match=re.escape(message)):
        from_mapping(drives(**left), "robot.yaml")


def test_an_unreadable_flat_endpoints_file_is_a_config_error_at_build_time(tmp_path: Path) -> None:
    raw = {**drives(firmware="0.6", watchdog_timeout_s=0.2, flat_endpoints=str(tmp_path / "missing.json")),
           "bus": {"interface": "virtual", "channel": f"cfg-{tmp_path.name}"}}
    with pytest.raises(ConfigError, match=r"drives.left: .*missing.json: cannot read flat_endpoints.json"):
        backend_for(from_mapping(raw)).build_hardware()


def test_a_readable_flat_endpoints_file_builds(tmp_path: Path) -> None:
    path = tmp_path / "fe.json"
    path.write_text(json.dumps({"fw_version": "0.6.10", "hw_version": "5.2.0", "endpoints": {
        "axis0.config.watchdog_timeout": {"id": 1, "type": "float"},
        "axis0.config.enable_watchdog": {"id": 2, "type": "bool"}}}))
    raw = {**drives(firmware="0.6", watchdog_timeout_s=0.2, flat_endpoints=str(path)),
           "bus": {"interface": "virtual", "channel": f"cfg-{tmp_path.name}"}}
    hw = backend_for(from_mapping(raw)).build_hardware()
    try:
        assert hw.left.status().state == "UNKNOWN"
    finally:
        hw.close()


def test_the_sim_emulates_the_firmware_of_each_wheel() -> None:
    from sim_bus.odrive import AxisMount
    from sim_bus.odrive.axis06 import Odrive06Mount

    cfg = load(REPO / "config" / "sim.yaml", ["sim.odrive_firmware={left: '0.6'}", "sim.odrive_product=pro",
                                             "sim.odrive_fw_version=[0, 6, 11]"])
    params = backend_for(cfg).sim_params()  # type: ignore[attr-defined]
    assert type(params.right_axis) is AxisMount
    assert isinstance(params.left_axis, Odrive06Mount)
    assert (params.left_axis.product, params.left_axis.fw_version, params.left_axis.node_id) == ("pro", (0, 6, 11), 1)
    both = backend_for(load(REPO / "config" / "sim.yaml", ["sim.odrive_firmware='0.6'"])).sim_params()  # type: ignore[attr-defined]
    assert isinstance(both.right_axis, Odrive06Mount) and isinstance(both.left_axis, Odrive06Mount)


def test_the_s1_example_config_speaks_0_6_at_250_kbit_s_on_nodes_1_and_2() -> None:
    cfg = load(REPO / "config" / "odrive-s1-can0.yaml")
    assert (cfg.drives.right.firmware, cfg.drives.left.firmware) == ("0.6", "0.6")  # type: ignore[union-attr]
    assert (cfg.drives.right.node_id, cfg.drives.left.node_id) == (1, 2)  # type: ignore[union-attr]
    assert "bitrate 250000" in (REPO / "config" / "odrive-s1-can0.yaml").read_text()
