"""Bad input of tire-ride that test/test_fuzz.py found: each refused with exit 2 naming its input and the
allowed range (never a traceback, never taken silently), and the file's road.* values read, not ignored."""
import json

import pytest

from ros2_tire_ride import cli
from ros2_tire_ride.cli.common import config_dir


def refusal(capsys, argv) -> str:
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert 'Traceback' not in err
    return err


@pytest.mark.parametrize('argv, want', [
    (['ring', '--n', '2', '--omega-bar', 'nan'], 'error: --omega-bar: nan rad/s is outside the allowed range [0, '),
    (['modes', '--omega-bar', '5000'], 'error: --omega-bar: '),
    (['response', '--omega-bar', '-1'], 'error: --omega-bar: '),
    (['response', '--omega-bar', '60', '--f-min', '-1'], '--f-min: -1.0 is outside the allowed range [0.001, 1000]'),
    (['response', '--omega-bar', '60', '--f-max', 'nan'], '--f-max: nan is outside the allowed range'),
    (['response', '--omega-bar', '60', '--f-min', '10', '--f-max', '1'], '--f-min: the band needs --f-min < --f-max'),
    (['response', '--omega-bar', '60', '--convention', 'thesis', '--f-min', '1'],
     '--f-min: applies to --convention physical only'),
    (['modes', '--shape-modes', '0'], '--shape-modes: applies with --shapes only'),
    (['modes', '--points', '0'], '--points: applies with --shapes only'),
    (['plot', 'ring-bifurcation', '--split', 'nan'], '--split: nan is outside the allowed range [0, 1e+06]'),
    (['weighting', '--name', 'Wk', '--frequencies', '1', '--sample-rate', 'nan'],
     '--sample-rate: applies with --digital only'),
    (['weighting', '--name', 'Wk', '--frequencies', '1', '--digital', '--sample-rate', '1e8'],
     '--sample-rate: 100000000.0 is outside the allowed range [10, 100000]'),
    (['weighting', '--name', 'Wk', '--frequencies', '1e200'], '--frequencies: '),
    (['weighting', '--name', 'Wk', '--frequencies', '400', '--digital', '--sample-rate', '100'],
     '--frequencies: 400 Hz is above the digital filter'),
    (['road', '--start', 'nan', '--length', '10'], '--start: nan is outside the allowed range'),
    # one sample of a_s (or an IndexError below one integration step) gave "not uncomfortable"
    (['comfort', '--duration', '0.0001', '--settle', '0'], '--duration: 0.0001 is outside the allowed range [1, 3600]'),
    (['weighting', '--name', 'Wk', '--frequencies', '1,,2'], "--frequencies: '1,,2': item 2 is empty"),
    (['plot', 'comfort-spectra', '--speeds', '19.2,101'], '--speeds: 101.0 is outside the allowed range [0, 100] m/s'),
    (['road', '--length', '10', '--dx', '1e3'], '--dx: 1000 m is longer than the 10 m of road shown'),
    (['plot', 'ring-bifurcation', '--omega-bars', ''], '--omega-bars: need at least one value'),     # was 0:2:120
    # options of a road that is not driven (they were ignored)
    (['road', '--profile-mode', 'loop', '--length', '10'], '--profile-mode: applies to a measured profile'),
    (['road', '--seed', '5', '--road', 'none', '--events', 'bump@5:0.05:0.5'], '--seed: applies to a synthesized'),
    # options of another method or model (they were ignored)
    (['shapes', '--method', 'galerkin', '--axial-jump', 'consistent'],
     '--axial-jump: applies to --method exact only, not --method galerkin'),
    (['shapes', '--method', 'fem', '--harmonics', '3'],
     '--harmonics: applies to --method galerkin only, not --method fem'),
    (['modes', '--method', 'galerkin', '--elements', '30'], '--elements: applies to --method fem only'),
    (['plot', 'campbell', '--elements', '10', '--out', 'x.png'], '--elements: applies to --method fem only, not '
     '--method galerkin'),
    (['plot', 'mode-shapes', '--method', 'fem', '--axial-jump', 'printed', '--out', 'x.png'],
     '--axial-jump: applies to --method exact only'),
    (['plot', 'mode-shapes', '--harmonics', '10', '--out', 'x.png'], '--harmonics: applies to --method galerkin'),
    (['response', '--model', '2dof', '--omega-bar', '60', '--harmonics', '5'],
     '--harmonics: applies to --model hybrid only, not --model 2dof'),
    (['demo', '--duration', 'nan'], '--duration: nan is outside the allowed range (0, 3600]'),
    (['demo', '--duration', '-1'], '--duration: -1.0 is outside the allowed range (0, 3600]'),
    (['demo', '--clock-rate', '-2'], '--clock-rate: -2.0 is outside the allowed range [0, 1000]'),
    (['demo', '--speed-change', '0'], '--speed-change: 0.0 must be a speed > 0 m/s'),
    # the road publisher refused it, and the demo printed "speed set to 500 m/s" and went on at 19.2
    (['demo', '--speed-change', '500'], '--speed-change: 500.0 is outside the allowed range [0, 100] m/s (as speed)'),
    (['iri', '--road', 'none', '--events', 'bump@5:0.05:0.5', '--start', 'inf'], '--start: inf is outside'),
    (['iri', '--road', 'none', '--events', 'bump@5:0.05:0.5', '--segment', '1e-9'],
     '--segment: 1e-09 m over 40.5 m of road is 4.05e+10 segments; allowed at most 1e+06'),
    (['road', '--road', 'none', '--events', 'bump@1e300:0.05:0.5'], '--events: item 1'),
    (['road', '--road', 'none', '--events', 'bump@5:0.05:1e-300'], 'length 1e-300 m is not allowed; allowed: [0.001'),
    (['road', '--seed', '99999999999999999999', '--length', '10'], '--seed: 99999999999999999999 is outside the'),
])
def test_bad_options_are_refused_naming_them(capsys, argv, want):
    assert want in refusal(capsys, [*argv, '--json'])


def test_demo_record_wants_a_new_directory(capsys, tmp_path):
    """--record refuses an existing path (the recorder would fail only once the suite runs) and a path in
    no directory, before any node starts."""
    err = refusal(capsys, ['demo', '--record', str(tmp_path)])
    assert f'--record: {tmp_path} exists already; the bag needs a new directory' in err
    err = refusal(capsys, ['demo', '--record', str(tmp_path / 'no' / 'bag')])
    assert f"--record: {tmp_path / 'no' / 'bag'}: no directory {tmp_path / 'no'} to create it in" in err


@pytest.mark.parametrize('key, rate', [('model.publish_rate', 300.0), ('sensors.rate', 300.0)])
def test_rates_that_do_not_divide_the_integration_rate_are_refused_before_anything_runs(capsys, tmp_path, key,
                                                                                       rate):
    """bag simulate raised the integrator's ValueError as a traceback; the demo started its four nodes, the
    observer exited 2 and the demo 1 with its log."""
    section, name = key.split('.')
    f = tmp_path / 'p.yaml'
    f.write_text(f'{section}:\n  {name}: {rate}\n')
    want = f'{key}: 300 Hz must divide model.integration_rate = 2000 Hz'
    assert want in refusal(capsys, ['demo', '--params', str(f), '--duration', '1'])
    assert want in refusal(capsys, ['bag', 'simulate', str(tmp_path / 'no_road_bag_needed'), '--params', str(f),
                                    '--out', str(tmp_path / 'out')])
    assert not (tmp_path / 'out').exists()


def test_weighting_reads_params_only_for_the_digital_filters_rate(capsys, tmp_path):
    """--params gives --digital its default rate (model.integration_rate); it is refused where nothing reads it."""
    f = tmp_path / 'p.yaml'
    f.write_text('model:\n  integration_rate: 1000.0\n')
    assert cli.main(['weighting', '--name', 'Wk', '--frequencies', '1', '--digital', '--params', str(f), '--json']) == 0
    d = json.loads(capsys.readouterr().out)
    assert d['sample_rate'] == 1000.0 and str(f) in d['sample_rate_source']
    assert cli.main(['weighting', '--name', 'Wk', '--frequencies', '1', '--digital', '--json']) == 0   # thesis.yaml
    assert json.loads(capsys.readouterr().out)['sample_rate'] == 2000.0
    err = refusal(capsys, ['weighting', '--name', 'Wk', '--frequencies', '1', '--params', str(tmp_path / 'nope.yaml')])
    assert '--params: applies with --digital only' in err and 'nope.yaml' in err
    err = refusal(capsys, ['weighting', '--name', 'Wk', '--frequencies', '1', '--digital', '--params', str(f),
                           '--sample-rate', '500'])
    assert '--params: not read' in err


def test_the_files_road_is_read_and_refused_under_its_name(capsys, tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('road:\n  events: "garbage@@"\n')
    assert 'road.events: item 1' in refusal(capsys, ['comfort', '--params', str(bad), '--duration', '1', '--json'])
    flat = tmp_path / 'flat.yaml'
    flat.write_text('road:\n  model: none\n')
    assert 'error: road.model:' in refusal(capsys, ['comfort', '--params', str(flat), '--duration', '1', '--json'])
    ev = tmp_path / 'events.yaml'
    ev.write_text('road:\n  model: none\n  events: "bump@5:0.05:0.5"\n')
    assert cli.main(['road', '--params', str(ev), '--json']) == 0
    d = json.loads(capsys.readouterr().out)
    assert [e['position_m'] for e in d['events']] == [5.0] and d['road'] == {'kind': 'flat'}
    assert cli.main(['road', '--params', str(ev), '--events', '', '--road', 'C', '--length', '10', '--json']) == 0
    assert json.loads(capsys.readouterr().out)['events'] == []          # the options replace the file's


def test_road_synthesis_size_is_refused_before_allocating(capsys, tmp_path):
    f = tmp_path / 'p.yaml'
    f.write_text('road:\n  length: 1000000.0\n  n_max: 1000.0\n')
    err = refusal(capsys, ['road', '--params', str(f), '--json'])
    assert 'road.n_max: 1000 cycle/m over road.length = 1e+06 m needs 5e+09 synthesis samples' in err
    assert 'allowed at most 1e+07' in err


def test_shipped_config_files_still_give_their_roads(capsys):
    for name in ('ride.yaml', 'thesis.yaml'):
        assert cli.main(['road', '--params', str(config_dir() / name), '--length', '20', '--json']) == 0
        assert json.loads(capsys.readouterr().out)['road']['kind'] == 'synthesized'


def test_profile_values_out_of_range_are_refused_with_their_line(capsys, tmp_path):
    """An elevation of 1e308 m overflowed the road summary's r.m.s. (TypeError) and gave IRI inf, exit 0."""
    f = tmp_path / 'p.csv'
    f.write_text('distance_m,elevation_m\n0,0\n1,1e308\n2,0\n')
    err = refusal(capsys, ['road', '--profile', str(f), '--json'])
    assert f'{f}:3: elevation_m 1e+308 m is outside the allowed range [-10000, 10000] m' in err
    f.write_text('distance_m,elevation_m\n0,0\n1e12,0.01\n')
    assert f'{f}:3: distance_m 1e+12 m is outside' in refusal(capsys, ['iri', '--profile', str(f), '--json'])
    f.write_text('distance_m,elevation_m\n0,0\n1e-12,0.01\n2,0\n')        # a_w 2e11 m/s^2, exit 0
    assert 'samples are at least 0.0001 m apart' in refusal(capsys, ['comfort', '--profile', str(f), '--json'])


def test_iri_of_no_road_is_refused(capsys, tmp_path):
    """IRI 0 of flat road was reported for a span outside the profile, a span with none of the events, and a
    profile shorter than the golden car's 11-m start."""
    profile = str(config_dir() / 'example_profile.csv')
    err = refusal(capsys, ['iri', '--profile', profile, '--start', '100', '--length', '10', '--json'])
    assert '--start: 100..110 m lies outside the profile 0..50 m' in err
    err = refusal(capsys, ['iri', '--road', 'none', '--events', 'bump@5:0.05:0.5', '--start', '1000', '--length',
                           '10', '--json'])
    assert 'holds none of the events' in err
    f = tmp_path / 'p.csv'
    f.write_text('distance_m,elevation_m\n0,0\n1,0\n')
    assert 'the IRI needs at least 11 m' in refusal(capsys, ['iri', '--profile', str(f), '--json'])


@pytest.mark.parametrize('argv', [['ring', '--n', '2', '--params', ''], ['road', '--profile', ''],
                                  ['plot', 'campbell', '--out', '']])
def test_an_empty_path_is_refused_as_such(capsys, argv):
    """Path('') is '.': the errors said '.: cannot read parameter file: Is a directory'."""
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 2 and ': an empty path; give a file or directory name' in capsys.readouterr().err


def test_output_into_a_closed_pipe_ends_quietly():
    """`tire-ride ... | head`: exit 141 (SIGPIPE's status) and nothing on stderr, not a BrokenPipeError
    traceback (the output, 2 MB, is far beyond a pipe's buffer)."""
    import subprocess
    import sys
    from pathlib import Path
    p = subprocess.Popen([str(Path(sys.executable).parent / 'tire-ride'), 'shapes', '--json', '--points', '5001'],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p.stdout.read(100)
    p.stdout.close()
    err = p.stderr.read().decode()
    assert p.wait(timeout=120) == 141 and err == '', err


def test_iri_segment_defaults_to_the_files_roughness_segment_length(capsys, tmp_path):
    """tire-ride iri (and bag iri) ignored roughness.segment_length for a fixed 100 m."""
    f = tmp_path / 'p.yaml'
    f.write_text((config_dir() / 'ride.yaml').read_text().replace('segment_length: 100.0', 'segment_length: 50.0'))
    argv = ['iri', '--road', 'none', '--events', 'bump@100:0.05:0.5', '--length', '200', '--json']
    for extra, want in (([], 100.0), (['--params', str(f)], 50.0), (['--params', str(f), '--segment', '25'], 25.0)):
        assert cli.main(argv + extra) == 0
        d = json.loads(capsys.readouterr().out)
        assert d['segment_m'] == want and len(d['segments']) == int(200 // want), (extra, d['segment_m'])


def test_plots_take_the_tire_damping_of_the_given_file(capsys, tmp_path):
    """response-psd and comfort-spectra took tire.eta from config/ride.yaml whatever --params said."""
    f = tmp_path / 'p.yaml'
    f.write_text((config_dir() / 'ride.yaml').read_text().replace('eta: 1.2e-4 ', 'eta: 0.005  '))
    for extra, want in (([], 1.2e-4), (['--params', str(f)], 0.005), (['--params', str(f), '--eta', '0'], 0.0)):
        assert cli.main(['plot', 'response-psd', '--omega-bars', '60', '--points', '200', '--json', *extra]) == 0
        assert json.loads(capsys.readouterr().out)['meta']['eta'] == want, extra
