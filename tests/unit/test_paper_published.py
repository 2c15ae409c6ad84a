"""The paper's published values ship as package data and load without anything outside the package."""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path

import pytest

from wmr_drive.tools.paper import published as pp

ROOT = Path(__file__).resolve().parents[2]


def test_the_default_is_the_package_data_next_to_the_module() -> None:
    pub = pp.load_published()
    assert pub.source == f"wmr_drive/tools/paper/{pp.PACKAGE_TABLES} (package data)"  # where it really is
    resource = resources.files("wmr_drive.tools.paper").joinpath(pp.PACKAGE_TABLES)
    assert resource.is_file()
    assert Path(pp.__file__).with_name(pp.PACKAGE_TABLES).is_file()
    # a few values as the paper prints them (Tables II, III, IV, V and the Section V text)
    assert pub.get("table_2_position", "x", "time_s", "A") == 2.87
    assert pub.get("table_2_position", "y", "time_s", "C") == 0.012
    assert pub.get("table_3_orientation", "limit_rad", "B") == "1.34~0.23"
    assert pub.get("table_4_body_velocity", "min_m_s", "A") == -1.695
    assert pub.get("table_5_wheel_speeds", "worn_wheel_2", "wheel_2_mean_rad_s") == 0.36
    assert pub.get("section_5_text", "c_heading_error_rad") == 0.75
    assert pub.get("table_7_gains_with_radius_error")[2]["C2"] == 0.875


def test_pyproject_ships_the_data_file_in_a_non_editable_install() -> None:
    with (ROOT / "pyproject.toml").open("rb") as f:
        package_data = tomllib.load(f)["tool"]["setuptools"]["package-data"]["wmr_drive"]
    assert f"tools/paper/{pp.PACKAGE_TABLES}" in package_data
    assert (ROOT / "wmr_drive" / "tools" / "paper" / pp.PACKAGE_TABLES).is_file()


def test_another_file_laid_out_the_same_way_replaces_the_default(tmp_path: Path) -> None:
    path = tmp_path / "tables.yaml"
    path.write_text("table_4_body_velocity:\n  max_m_s: {A: 9.5}\n", encoding="utf-8")
    pub = pp.load_published(path)
    assert pub.source == str(path)
    assert pub.get("table_4_body_velocity", "max_m_s", "A") == 9.5
    assert pub.get("table_2_position", "x", "time_s", "A") is None  # nothing falls back to the default


@pytest.mark.parametrize(("text", "why"), [(None, "not readable"), ("a: [1,\n", "not valid YAML")])
def test_a_missing_or_broken_file_gives_no_values_and_says_why(tmp_path: Path, text: str | None,
                                                                 why: str) -> None:
    path = tmp_path / "tables.yaml"
    if text is not None:
        path.write_text(text, encoding="utf-8")
    pub = pp.load_published(path)
    assert pub.data == {}
    assert why in pub.source and "n/a" in pub.source
