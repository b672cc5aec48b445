"""Machine description: defaults, YAML loading and validation."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from engraver_ros.core import ConfigError, MachineParams, load_machine_params
from engraver_ros.core.params import read_ros_parameters

CONFIG = Path(__file__).resolve().parents[2] / 'config'


def test_machine_yaml_matches_defaults() -> None:
    assert load_machine_params(CONFIG / 'machine.yaml') == MachineParams()


def test_machine_yaml_documents_every_field_with_a_unit_and_source() -> None:
    text = (CONFIG / 'machine.yaml').read_text()
    for name in MachineParams.field_names():
        line = next(ln for ln in text.splitlines() if ln.strip().startswith(f'{name}:'))
        assert '[' in line.split('#', 1)[1], f'{name} has no unit'
        assert ('paper' in line) or ('choice' in line) or ('standard' in line), name


def test_paper_values() -> None:
    p = MachineParams()
    assert (p.r1_m, p.r2_m, p.platform_mass_kg) == (0.378, 0.25, 35.0)
    assert p.rod_mass_kg == 25.0


@pytest.mark.parametrize(('field', 'value', 'match'), [
    ('platform_mass_kg', -1.0, 'platform_mass_kg must be > 0'),
    ('cylinder_mass_kg', -0.1, 'cylinder_mass_kg must be >= 0'),
    ('r2_m', 0.5, 'r2_m .* must be smaller than r1_m'),
    ('rod_length_min_m', 0.7, 'rod_length_min_m .* must be smaller than rod_length_max_m'),
    ('zp_min_m', 0.6, 'zp_min_m .* must be smaller than zp_max_m'),
    ('tilt_max_rad', 1.6, 'tilt_max_rad must be < pi/2'),
    ('home_zp_m', 0.9, 'home_zp_m'),
    ('gravity_m_s2', math.nan, 'gravity_m_s2 must be finite'),
    ('r1_m', 'big', 'r1_m must be a number'),
    ('platform_inertia_kg_m2', (0.1, 0.1, 5.0), 'triangle inequality'),
    ('chain_inertia_kg_m2', (0.1, 0.1), 'chain_inertia_kg_m2 must have 3 entries'),
])
def test_validation_names_the_field(field: str, value: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        MachineParams(**{field: value})  # type: ignore[arg-type]


def test_the_tool_table_builds_each_tool_by_number() -> None:
    """The default table: a 90-degree and a 60-degree V-bit and a 1 mm ball end, whose
    profiles meet their closed forms at a radius, and each tool's length offset."""
    from engraver_ros.core.tool import BallEnd, FlatEnd, VBit

    p = MachineParams()
    table = p.tool_table
    assert sorted(table) == [1, 2, 3]
    assert table[1] == VBit(2, 0.006, math.pi / 2.0, 0.0002)
    assert table[2] == VBit(1, 0.006, math.pi / 3.0, 0.0001)
    assert table[3] == BallEnd(2, 0.008, 0.0005)
    r = 0.0003
    assert table[1].height_above_tip(np.array([r]))[0] == pytest.approx(r - 0.0001, abs=1e-15)
    assert table[2].height_above_tip(np.array([r]))[0] == pytest.approx(
        (r - 0.00005) / math.tan(math.pi / 6.0), abs=1e-15)
    assert p.tool_offsets_by_number == {1: 0.0, 2: 0.01, 3: 0.025}
    flat = MachineParams(tool_numbers=(7,), tool_length_offsets_m=(0.002,),
                         tool_shapes=('flat_end',), tool_diameters_m=(0.003,),
                         tool_included_angles_rad=(0.0,), tool_flutes=(4,),
                         tool_flute_lengths_m=(0.01,))
    assert flat.tool_table == {7: FlatEnd(4, 0.01, 0.003)}
    assert flat.tool_offsets_by_number == {7: 0.002}


@pytest.mark.parametrize(('field', 'value', 'match'), [
    ('tool_flutes', (2, 1), 'tool_flutes has 2 entries, tool_numbers 3: the tool table needs '
     'one entry per tool'),
    ('tool_numbers', (1, 1, 3), r'tool_numbers must be unique and >= 1, got \(1, 1, 3\)'),
    ('tool_numbers', (0, 1, 2), 'tool_numbers must be unique and >= 1'),
    ('tool_numbers', (1.0, 2, 3), 'tool_numbers must be a non-empty list of whole numbers'),
    ('tool_shapes', ('v_bit', 'drill', 'ball_end'), 'tool_shapes must be a non-empty list of '
     'v_bit, ball_end, flat_end'),
    ('tool_included_angles_rad', (1.0, 1.0, 1.0), r'tool 3 \(entry 3 of the tool table\): '
     'included_angle_rad is for a v_bit only'),
    ('tool_included_angles_rad', (math.pi, 1.0, 0.0), r'tool 1 .*angle_rad must be in \(0, pi\)'),
    ('tool_diameters_m', (0.0002, 0.0001, 0.0), r'tool 3 .*diameter_m must be > 0 for a '
     'ball_end'),
    ('tool_flutes', (0, 1, 2), 'tool 1 .*flutes must be >= 1'),
    ('tool_flute_lengths_m', (0.006, -0.001, 0.008), 'tool 2 .*flute_length_m must be > 0'),
    ('tool_diameters_m', (0.0002, math.nan, 0.001), 'tool_diameters_m must be finite'),
])
def test_a_bad_tool_table_names_the_list_and_the_tool(field: str, value: object,
                                                       match: str) -> None:
    with pytest.raises(ValueError, match=match):
        MachineParams(**{field: value})  # type: ignore[arg-type]


def test_a_tool_table_entry_in_a_file_is_refused_with_its_key(tmp_path: Path) -> None:
    f = tmp_path / 'm.yaml'
    f.write_text(full_machine(tool_shapes='[v_bit, v_bit, drill]'))
    with pytest.raises(ConfigError, match=r'm.yaml: machine.tool_shapes must be a non-empty '
                       'list of v_bit, ball_end, flat_end'):
        load_machine_params(f)


def test_scaled_copy() -> None:
    p = MachineParams(payload_mass_kg=1.0)
    s = p.scaled(1.2)
    assert s.platform_mass_kg == pytest.approx(42.0)
    assert s.rod_mass_kg == pytest.approx(30.0)
    assert s.payload_mass_kg == pytest.approx(1.2)
    assert s.platform_inertia_kg_m2 == pytest.approx((0.72, 0.72, 1.32))
    assert s.r1_m == p.r1_m and s.tool_length_m == p.tool_length_m
    assert p.scaled(1.0, payload_kg=3.0).payload_mass_kg == 3.0
    with pytest.raises(ValueError, match='mass_scale'):
        p.scaled(0.0)


def test_unknown_parameter_in_file(tmp_path: Path) -> None:
    f = tmp_path / 'm.yaml'
    f.write_text('/**:\n  ros__parameters:\n    machine:\n      r1: 0.4\n')
    with pytest.raises(ConfigError, match=r'm.yaml: unknown machine parameter machine.r1'):
        load_machine_params(f)


def full_machine(**changes: object) -> str:
    """config/machine.yaml's text with some values changed (``name=value``)."""
    text = (CONFIG / 'machine.yaml').read_text()
    for name, value in changes.items():
        text = re.sub(rf'(\n\s+{name}:)[^#\n]*', rf'\g<1> {value} ', text)
    return text


def test_bad_value_in_file_names_parameter_and_file(tmp_path: Path) -> None:
    f = tmp_path / 'm.yaml'
    f.write_text(full_machine(platform_mass_kg=-3.0))
    with pytest.raises(ConfigError, match=r'm.yaml: machine.platform_mass_kg must be > 0'):
        load_machine_params(f)


def test_a_machine_file_missing_a_key_is_refused(tmp_path: Path) -> None:
    f = tmp_path / 'm.yaml'
    f.write_text('/**:\n  ros__parameters:\n    machine:\n      platform_mass_kg: 3.0\n')
    with pytest.raises(ConfigError, match=r'm.yaml: missing machine parameter machine.r1_m '
                       r'and \d+ more'):
        load_machine_params(f)
    lacking = tmp_path / 'lacking.yaml'
    lacking.write_text(re.sub(r'\n\s+home_zp_m:[^\n]*', '', full_machine()))
    with pytest.raises(ConfigError, match=r'lacking.yaml: missing machine parameter '
                       r'machine.home_zp_m \(every machine'):
        load_machine_params(lacking)
    assert load_machine_params(CONFIG / 'machine.yaml') == MachineParams()


def test_missing_and_malformed_files(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match='cannot read parameter file'):
        load_machine_params(tmp_path / 'absent.yaml')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**: [unclosed\n')
    with pytest.raises(ConfigError, match='not valid YAML'):
        load_machine_params(bad)
    plain = tmp_path / 'plain.yaml'
    plain.write_text('machine:\n  r1_m: 0.4\n')
    with pytest.raises(ConfigError, match='no ros__parameters'):
        load_machine_params(plain)


def test_node_sections_merge_over_wildcard(tmp_path: Path) -> None:
    f = tmp_path / 'p.yaml'
    f.write_text(full_machine(r1_m=0.40) +
                 '/plant_simulator:\n  ros__parameters:\n    machine:\n      r1_m: 0.41\n'
                 'controller:\n  ros__parameters:\n    machine:\n      r1_m: 0.42\n')
    assert read_ros_parameters(f, 'plant_simulator')['machine.r1_m'] == 0.41
    assert read_ros_parameters(f, 'controller')['machine.r1_m'] == 0.42
    assert read_ros_parameters(f, 'other')['machine.r1_m'] == 0.40
    assert load_machine_params(f, 'plant_simulator').r1_m == 0.41
