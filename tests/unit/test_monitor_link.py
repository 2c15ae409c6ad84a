"""`wmr-drive monitor` shows the link state, and a line per link that is down or was lost."""

from __future__ import annotations

from wmr_drive.cli.monitor import render


def robot(status: dict[str, object]) -> dict[str, object]:
    return {"id": "sim1", "alive": True, "status": status, "pose": {"t": 100.0}}


def test_a_connected_link_shows_in_the_state_line_only() -> None:
    text = render([robot({"state": "IDLE", "link": "connected", "links": [
        {"name": "CAN socketcan can0", "state": "connected", "error": "", "losses": 0, "reconnects": 0}]})], 100.0)
    assert "link connected" in text and "  link    " not in text


def test_a_lost_link_shows_its_name_state_counts_and_last_error() -> None:
    text = render([robot({"state": "FAULT", "link": "reconnecting", "fault": "link CAN socketcan can0 lost: x",
                          "links": [{"name": "CAN socketcan can0", "state": "reconnecting", "losses": 1,
                                     "reconnects": 0, "error": "rebuild: OSError: [Errno 19] No such device"}]})],
                  100.0)
    assert "state FAULT" in text and "link reconnecting" in text
    assert ("  link    CAN socketcan can0: reconnecting, 1 lost, 0 back; last error: rebuild: OSError: "
            "[Errno 19] No such device") in text
