"""The parameter schema (model/parameters.py): one rule for numbers, files read strictly by name,
defaults said, the tire's derived quantities against their closed forms."""
import math

import pytest

from ros2_tire_ride.model.parameters import (
    SPECS,
    HybridParameters,
    ParameterError,
    TireParameters,
    closest_name,
    flatten_ros_yaml,
    hybrid_from_flat,
    read_parameter_file,
    validate_value,
)

from support import CONFIG, ROOT


def test_one_rule_for_integers_and_floats():
    """An integer is a valid float; a float without a fractional part a valid integer (issue 11)."""
    assert validate_value('vehicle.k', 20000) == 20000.0 and isinstance(validate_value('vehicle.k', 20000), float)
    assert validate_value('model.harmonics', 10.0) == 10 and isinstance(validate_value('model.harmonics', 10.0), int)
    for name, bad, word in [('model.harmonics', 10.5, 'not an integer'), ('vehicle.k', 'stiff', 'not a number'),
                            ('vehicle.k', True, 'not a number'), ('vehicle.k', math.nan, 'not finite'),
                            ('vehicle.k', -1.0, 'outside the allowed range'), ('road.model', 'Q', 'allowed')]:
        with pytest.raises(ParameterError, match=f'^{name}: .*{word}'):
            validate_value(name, bad)


def test_every_default_passes_its_own_schema():
    for name, spec in SPECS.items():
        assert validate_value(name, spec.default) == spec.default, name


def test_flatten_merges_node_sections_later_wins():
    doc = {'/**': {'ros__parameters': {'vehicle': {'k': 1.0, 'm_s': 2.0}}},
           'hybrid_model_node': {'ros__parameters': {'vehicle': {'k': 3.0}, 'frame_id': 'x'}}}
    assert flatten_ros_yaml(doc) == {'vehicle.k': 3.0, 'vehicle.m_s': 2.0, 'frame_id': 'x'}
    assert flatten_ros_yaml({'vehicle': {'k': 4.0}}) == {'vehicle.k': 4.0}


def test_unknown_key_names_the_closest_known(tmp_path):
    f = tmp_path / 'p.yaml'
    f.write_text('/**:\n  ros__parameters:\n    vehicle:\n      K: 99999.0\n')
    with pytest.raises(ParameterError, match=r"vehicle\.K.*vehicle\.k"):
        read_parameter_file(f)
    assert closest_name('vehicel.k') == 'vehicle.k' and closest_name('K') == 'vehicle.k'
    assert closest_name('completely_unrelated_words') is None


def test_defaults_are_said_and_strict_refuses_them(tmp_path):
    f = tmp_path / 'p.yaml'
    f.write_text('/**:\n  ros__parameters:\n    vehicle:\n      k: 20000\n')
    pf = read_parameter_file(f)
    assert pf.values['vehicle.k'] == 20000.0 and 'vehicle.k' not in pf.defaulted
    assert 'tire.a' in pf.defaulted and "tire.a = 0.32" in pf.default_note()
    assert pf.default_note(['vehicle.k']) is None
    with pytest.raises(ParameterError, match='not set .strict.*tire.a'):
        read_parameter_file(f, strict=True)
    read_parameter_file(f, strict=True, names=['vehicle.k'])       # the names asked for are set


def test_shipped_files_set_every_parameter_the_suite_reads():
    assert read_parameter_file(CONFIG).defaulted == ()
    assert set(read_parameter_file(ROOT / 'config' / 'thesis.yaml').defaulted) <= {
        'publish_clock', 'clock_rate', 'publish_period', 'wait_for_subscribers', 'lockstep.consumers',
        'lockstep.lead', 'lockstep.timeout', 'end_time'}


def test_thesis_tire_derived_quantities_by_hand():
    """The thesis tire (a = 0.32 m, b = 0.16 m, h = 8 mm, rho = 1200 kg/m^3, E = 490 MPa,
    p = 206.91 kPa), worked by hand: A = 1.28e-3 m^2, I = 6.8267e-9 m^4, m_t = 2 pi a rho A =
    3.0882 kg, N0 = p a b = 10593.8 N at rest and + rho A a^2 omega_bar^2 = 12166.7 N at
    omega_bar = 100 (eq. 2.1), critical speed sqrt(E/rho)/a = 1996.9 rad/s (eq. 2.2)."""
    t = TireParameters()
    assert t.A == pytest.approx(1.28e-3, rel=1e-12)
    assert t.I == pytest.approx(6.82667e-9, rel=1e-5)
    assert t.m_t == pytest.approx(3.0882, rel=1e-4)
    assert t.N0(0.0) == pytest.approx(10593.79, rel=1e-6)
    assert t.N0(100.0) == pytest.approx(12166.65, rel=1e-6)
    assert t.critical_omega_bar == pytest.approx(1996.9, rel=1e-4)
    p = HybridParameters(t, omega_bar=100.0)
    assert p.speed == pytest.approx(32.0, rel=1e-15)
    assert p.with_speed(19.2).omega_bar == pytest.approx(60.0, rel=1e-15)
    with pytest.raises(ParameterError, match='critical speed'):
        HybridParameters(t, omega_bar=t.critical_omega_bar)


def test_hybrid_from_flat_takes_every_tire_and_vehicle_value():
    values = read_parameter_file(CONFIG).values
    p = hybrid_from_flat(values, speed=12.8)
    assert p.omega_bar == pytest.approx(12.8 / values['tire.a'], rel=1e-15)
    assert p.vehicle.k == values['vehicle.k'] and p.vehicle.c == values['vehicle.c']
    assert p.tire.eta == values['tire.eta'] and p.tire.E == values['tire.E']


# ---------------------------------------------------------------- bad input found by test/test_fuzz.py

@pytest.mark.parametrize('value', [math.inf, -math.inf, math.nan])
def test_an_integer_parameter_refuses_nonfinite_as_not_finite(value):
    with pytest.raises(ParameterError, match=r'^model\.harmonics: .*not finite; allowed range \[0, 60\]'):
        validate_value('model.harmonics', value)


def test_a_huge_whole_number_is_out_of_range_not_a_non_integer():
    for value in (99999999999999999999, 10 ** 400, 1e300):
        with pytest.raises(ParameterError, match=r'^road\.seed: .*outside the allowed range \[0, 2147483647\]'):
            validate_value('road.seed', value)
    with pytest.raises(ParameterError, match=r'^vehicle\.k: .*outside the allowed range'):
        validate_value('vehicle.k', 10 ** 400)          # an int too large for a float


def test_the_hub_mass_has_a_positive_lower_bound():
    """m_w = 0 makes the hub's mass matrix singular: refused, with the range."""
    with pytest.raises(ParameterError, match=r'^vehicle\.m_w: 0.* allowed range \[0\.1, 10000\] kg'):
        validate_value('vehicle.m_w', 0)
    assert validate_value('vehicle.m_w', 0.1) == 0.1


def test_the_closest_name_is_the_nearest_by_edit_distance_same_section_first():
    assert closest_name('road.n_mai') == 'road.n_max'          # one edit; road.n_min is two
    assert closest_name('road.n_mix') == 'road.n_min'
    assert closest_name('vehicle.K') == 'vehicle.k' and closest_name('spede') == 'speed'


@pytest.mark.parametrize('text, name', [
    ('/**:\n  ros__parameters: 5\n', '/**.ros__parameters'),
    ('/**:\n  ros__parameters: [1, 2]\n', '/**.ros__parameters'),
    ('/**:\n  ros__parameters:\n    speed: 10.0\nspede: 3\n', 'spede: not a node section'),
    ('/**:\n  ros__parameters:\n    speed: 10.0\nextra:\n  ros_parameters:\n    speed: 3\n', 'extra: not a node'),
    ('/**:\n  ros__parameters:\n    speed: 10.0\n  speed: 3\n', '/**.speed: beside ros__parameters'),
])
def test_a_ros_file_with_keys_ros_would_ignore_is_refused_naming_them(tmp_path, text, name):
    f = tmp_path / 'p.yaml'
    f.write_text(text)
    with pytest.raises(ParameterError) as exc:
        read_parameter_file(f)
    assert str(f) in str(exc.value) and name in str(exc.value), exc.value


def test_ros_files_empty_sections_and_namespaces_are_read():
    assert flatten_ros_yaml({'/**': {'ros__parameters': None}}) == {}
    doc = {'/**': {'ros__parameters': {'speed': 1.0}}, 'ns': {'hybrid_model_node': {'ros__parameters': {'speed': 2.0}}}}
    assert flatten_ros_yaml(doc) == {'speed': 2.0}
    assert flatten_ros_yaml({'ros__parameters': {'speed': 3.0}}) == {'ros__parameters.speed': 3.0}   # plain


def test_a_file_not_in_utf8_is_refused_naming_it(tmp_path):
    f = tmp_path / 'p.yaml'
    f.write_bytes('speed: 19.2 # \xe9\n'.encode('latin-1'))
    with pytest.raises(ParameterError, match='not UTF-8') as exc:
        read_parameter_file(f)
    assert str(f) in str(exc.value)


@pytest.mark.parametrize('text, want', [
    ('tire:\n  a: 0.3\ntire:\n  a: 0.5\n', "key 'tire' given twice (lines 1 and 3)"),      # a whole block dropped
    ('tire:\n  a: 0.3\n  a: 0.5\n', "key 'a' given twice (lines 2 and 3)"),
    ('/**:\n  ros__parameters:\n    speed: 10.0\n    speed: 20.0\n', "key 'speed' given twice"),
])
def test_a_key_given_twice_is_refused_naming_both_lines(tmp_path, text, want):
    """YAML kept the last of two equal keys and dropped the other without a word."""
    f = tmp_path / 'p.yaml'
    f.write_text(text)
    with pytest.raises(ParameterError, match='given twice') as exc:
        read_parameter_file(f)
    assert str(f) in str(exc.value) and want in str(exc.value)


def test_a_value_out_of_range_names_the_file_too(tmp_path):
    f = tmp_path / 'p.yaml'
    f.write_text('tire:\n  a: -1\n')
    with pytest.raises(ParameterError) as exc:
        read_parameter_file(f)
    assert str(exc.value) == f'{f}: tire.a: -1.0 is outside the allowed range (0.05, 2] m'
