"""``tire-ride iri``, ``tire-ride bag iri`` and ``tire-ride plot roughness`` (cli/roughness.py, bag/roughness.py):
the commands give what model/roughness.py computes for the same samples, built here independently."""
import json
from types import SimpleNamespace

import numpy as np
import pytest

from ros2_tire_ride import cli
from ros2_tire_ride.bag.roughness import road_drives
from ros2_tire_ride.cli.common import config_dir
from ros2_tire_ride.model.parameters import load_parameter_file
from ros2_tire_ride.model.road import iso8608_road, synthesize_road
from ros2_tire_ride.model.road_events import load_profile_csv, road_from_values
from ros2_tire_ride.model.roughness import iri_segments, iso8608_fit, profile_roughness

from bag_support import write_road_bag
from support import CONFIG


def _json(capsys, *argv):
    rc = cli.main([*argv, '--json'])
    out = capsys.readouterr()
    assert rc == 0, out.err
    return json.loads(out.out)


def test_iri_of_a_synthesized_road_is_the_model_on_the_same_samples(capsys):
    """--road iso8608:C --length 1000 --seed 1: the road publisher's synthesis (road.length, n_min,
    n_max of ride.yaml) sampled at 25 mm over 0..1000 m, IRI per 100 m and the ISO 8608 fit."""
    d = _json(capsys, 'iri', '--road', 'iso8608:C', '--length', '1000', '--seed', '1')
    v = load_parameter_file(CONFIG)
    road = synthesize_road(iso8608_road('C'), v['road.length'], 0.2 / v['road.n_max'], 1, v['road.n_min'],
                           v['road.n_max'])
    x = 0.025 * np.arange(40001)
    z, _ = road.evaluate(x)
    segs = iri_segments(z, 0.025, 100.0)
    assert len(d['segments']) == 10 and d['samples'] == 40001 and d['resampled_dx_m'] is None
    np.testing.assert_allclose([s['iri_m_per_km'] for s in d['segments']], [s['iri_m_per_km'] for s in segs],
                               rtol=1e-12)
    assert [s['start_m'] for s in d['segments']] == pytest.approx([100.0 * k for k in range(10)])
    fit = iso8608_fit(z, 0.025)
    assert d['iso8608']['class'] == fit['class'] == 'C'
    assert d['iso8608']['gd_n0_m3'] == pytest.approx(fit['gd_n0_m3'], rel=1e-12)
    assert set(d['iso8608']) >= {'class', 'gd_n0_m3', 'waviness'}


def test_iri_of_a_measured_profile_uses_its_own_samples(capsys):
    f = config_dir() / 'example_profile.csv'
    d = _json(capsys, 'iri', '--profile', str(f), '--segment', '20')
    p = load_profile_csv(f)
    ref = profile_roughness(p.distance_m, p.elevation_m, 20.0)
    assert d['iri_m_per_km'] == pytest.approx(ref['iri_m_per_km'], rel=1e-12)
    assert len(d['segments']) == len(ref['segments']) == 3
    assert d['road']['kind'] == 'measured'


def test_iri_text_and_refusals(capsys, tmp_path):
    assert cli.main(['iri', '--road', 'B', '--length', '300']) == 0
    out = capsys.readouterr().out
    assert 'IRI' in out and 'ISO 8608 class' in out and '\n       200..' in out
    for argv, word in [(['iri', '--segment', '0'], '--segment'), (['iri', '--road', 'Z'], '--road'),
                       (['iri', '--road', 'C', '--length', '0.2'], '--length'),
                       (['iri', '--dx', '-1'], '--dx')]:
        assert cli.main(argv) == 2
        err = capsys.readouterr().err
        assert word in err and 'Traceback' not in err, (argv, err)


def test_bag_iri_is_the_model_on_the_stream_with_standing_still_skipped(tmp_path, capsys):
    """A 20 s road bag at 19.2 m/s with the car standing between 6 and 8 s (the distance stays, as
    the spectral node sees it: samples that do not move on are skipped): the bag's IRI equals
    profile_roughness of the moving samples, resampled at 25 mm as the node does."""
    def speeds(t):
        return 0.0 if 6.0 <= t < 8.0 else 19.2
    bag = write_road_bag(tmp_path / 'road', seconds=20.0, fs=500.0, speeds=speeds, block=50)
    d = _json(capsys, 'bag', 'iri', str(bag))
    road = road_from_values(load_parameter_file(CONFIG))
    x = np.concatenate([xs for _, xs in _distances(20.0, 500.0, 50, speeds)])
    x = x[np.concatenate([[True], np.diff(x) > 0])]
    z, _ = road.evaluate(x)
    ref = profile_roughness(x, z, 100.0, force_resample=True)
    assert d['topic'] == '/road/profile' and 'drives' not in d
    assert d['end_m'] == pytest.approx(ref['end_m']) and ref['end_m'] > 300.0
    np.testing.assert_allclose([s['iri_m_per_km'] for s in d['segments']],
                               [s['iri_m_per_km'] for s in ref['segments']], rtol=1e-12)


def _distances(seconds, fs, block, speeds):
    """The distances of write_road_bag's blocks: (k0, distances)."""
    x = 0.0
    n = int(round(seconds * fs))
    for k0 in range(0, n, block):
        k = np.arange(k0, min(k0 + block, n))
        v = speeds(k0 / fs)
        yield k0, x + v * (k - k0) / fs
        x += v * k.size / fs


class _Bag:
    """Just the reader calls road_drives makes, over given blocks of (distance, elevation)."""

    def __init__(self, blocks):
        self.blocks, self.path = blocks, 'fake'

    def find_topic(self, *a, **k):
        return '/road/profile'

    def read(self, name):
        for b in self.blocks:
            x, z = b[:2]
            rate = b[2] if len(b) > 2 else np.zeros(len(z))
            yield 0, SimpleNamespace(distance=np.asarray(x, float), elevation=np.asarray(z, float),
                                     elevation_rate=np.asarray(rate, float), sample_period=1e-3, speed=19.2)


def test_drives_split_where_the_distance_goes_back_or_jumps_a_hole():
    blocks = [([0, 1, 2], [0, 1, 2]), ([3, 3, np.nan, 4], [3, 3, 9, 4]),    # standing, a NaN (1-m steps)
              ([5, 1, 2], [5, 1, 2]),                                      # restart inside a block
              ([0.5, 1.5], [0.5, 1.5]),                                    # and at a block's start
              ([9.0, 9.5], [9.0, 9.5]),                                    # a hole (7.5 m) at a block's start
              ([1e308, 1.5e308], [0, 0]), ([20, 21], [1e308, 1e308]),          # sums that overflow: left out
              ([9.6, 9.7], [1, 1], [0.0]), ([9.8], [1, 2])]                   # malformed: refused, as the node
    _, drives = road_drives(_Bag(blocks))
    want = [[0, 1, 2, 3, 4, 5], [1, 2], [0.5, 1.5], [9.0, 9.5]]
    assert [d[0].tolist() for d in drives] == want and [d[1].tolist() for d in drives] == want


def test_plot_roughness_data(capsys, tmp_path):
    out = tmp_path / 'r.png'
    d = _json(capsys, 'plot', 'roughness', '--road', 'D', '--length', '500', '--out', str(out))
    assert out.read_bytes()[:4] == b'\x89PNG'
    prof, iri, psd = d['panels']
    steps = iri['lines'][0]['y']
    assert len(steps) == 10 and steps[0] == steps[1]                 # a step per segment
    assert d['meta']['iri_m_per_km'] == pytest.approx(np.mean(steps), rel=0.05)
    assert 'class' in psd['title'] and len(psd['lines']) == 2 + 7 + 8
