"""Fuzz (issue 11, "Every bad input a clear answer"): parameter files, CLI arguments, road messages.

Three parts, each with ``hypothesis``:

1. parameter files: config/ride.yaml's schema (:data:`~ros2_tire_ride.model.parameters.SPECS`)
   mutated (out-of-range numbers, NaN/inf, strings, bools, lists where numbers go, integers where
   floats go and whole floats where integers go, misspelled and unknown keys, wrong nesting,
   non-mapping top levels, empty files, invalid YAML), read by ``read_parameter_file`` and by
   ``tire-ride modes`` / ``tire-ride comfort`` in-process;
2. CLI arguments of the offline subcommands (ring, modes, compare, shapes, response, weighting,
   comfort, road, iri, plot <figure> --json, bag info): valid values bounded to cheap ones, and
   huge / negative / zero integers, NaN / inf / text for numbers, odd road names and event specs;
3. road messages (``RoadProfile``) to a ``hybrid_model_node`` in its own process: NaN/inf samples,
   empty blocks, negative/huge/NaN speeds, sample periods 0/negative/tiny/huge, sequence jumps
   and repeats, stamps going backwards or jumping, interleaved with valid blocks.

The properties: an exit status 0 or 2 only, never a traceback (nor a numpy RuntimeWarning, the
trace of an unchecked number); every refusal names its input (the option, the dotted parameter
name or the file) and for a range says the range; a bad value is never taken silently (exit 0);
a valid mutation is taken; the node stays alive, counts every bad block on ``/diagnostics`` (or
names the refused speed in its log) and keeps publishing ``ride/state`` for the valid road after.

Defects the fuzzing found are listed in :data:`OPEN_DEFECTS`.  Each has a minimal case at the end
of its part, marked ``xfail(strict=True)`` (by :func:`known_defect`); while its id is listed, the
strategies leave that input out (or the check accepts that one answer), so the rest of the fuzz
stays green.  Fixing a defect: delete its id from :data:`OPEN_DEFECTS` -- the minimal case then
runs as a plain test and the fuzz draws that input again.

Deterministic by default (``derandomize``, no example database).  ``TIRE_RIDE_FUZZ=explore``
draws random examples, 25 times as many, to look for new defects.
"""
from __future__ import annotations

import contextlib
import copy
import io
import json
import math
import os
import re
import resource
import signal
import subprocess
import sys
import traceback
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from ros2_tire_ride.cli import main as cli_main
from ros2_tire_ride.model.parameters import NODE_PARAMETERS, SPECS, ParameterError, read_parameter_file

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config' / 'ride.yaml'
EXPLORE = os.environ.get('TIRE_RIDE_FUZZ', '') == 'explore'
HANG_S = 120            # an in-process CLI call longer than this is a hang (every valid value here is cheap)
MEMORY_HEADROOM = 4 << 30   # address space an in-process CLI call may add (a runaway allocation fails instead)

#: Open defects found by this fuzzing: id -> minimal input and what happens.  See the module docstring.
#: None is open: the 20 found so far are fixed and their minimal cases (``test_defect_*``) are plain tests.
OPEN_DEFECTS: dict[str, str] = {}


def open_defect(key: str) -> bool:
    return key in OPEN_DEFECTS


def known_defect(key: str):
    """``xfail(strict=True)`` for an open defect (a plain test once the id is deleted)."""
    if key in OPEN_DEFECTS:
        return pytest.mark.xfail(strict=True, reason=f'defect {key}: {OPEN_DEFECTS[key]}')
    return lambda test: test


def fuzz(examples: int):
    return settings(max_examples=examples * 25 if EXPLORE else examples, deadline=None,
                    derandomize=not EXPLORE, database=None, print_blob=EXPLORE,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much,
                                           HealthCheck.data_too_large, HealthCheck.function_scoped_fixture])


def lev(a: str, b: str) -> int:
    """Levenshtein distance."""
    prev = list(range(len(b) + 1))
    for i, ca in enumerate(a, 1):
        cur = [i]
        for j, cb in enumerate(b, 1):
            cur.append(min(prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (ca != cb)))
        prev = cur
    return prev[-1]


# ================================================================ running the CLI in-process

class Hang(BaseException):
    pass


def _on_alarm(signum, frame):
    raise Hang(f'no answer in {HANG_S} s')


@dataclass
class Answer:
    argv: list
    rc: object
    out: str
    err: str
    runtime_warnings: list = field(default_factory=list)

    def __str__(self):
        return (f'tire-ride {" ".join(map(repr, self.argv))}\n  -> exit {self.rc!r}\n  stderr: {self.err[-3000:]}'
                f'\n  runtime warnings: {self.runtime_warnings}')

    @property
    def subject(self) -> str | None:
        """What the error line names: 'NAME' of '...error: NAME: ...' (argparse: the option)."""
        m = re.search(r'error: the following arguments are required: (\S+?)(?:,|$)', self.err, re.M)
        if m is None:
            m = re.search(r'error: (?:argument )?(.+?): ', self.err)
        return m.group(1) if m else None


@contextlib.contextmanager
def _memory_guard():
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    try:
        with open('/proc/self/status') as f:
            vm = next(int(line.split()[1]) * 1024 for line in f if line.startswith('VmSize:'))
        limit = vm + MEMORY_HEADROOM
        if hard != resource.RLIM_INFINITY:
            limit = min(limit, hard)
        resource.setrlimit(resource.RLIMIT_AS, (limit, hard))
    except (OSError, ValueError, StopIteration):     # no /proc: no guard
        pass
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


def run_cli(argv) -> Answer:
    """``tire-ride argv`` in this process: exit status (argparse's SystemExit code too), stdout, stderr
    (a traceback if it raised), the numpy RuntimeWarnings; a hang and a runaway allocation are failures."""
    argv = [str(a) for a in argv]
    out, err = io.StringIO(), io.StringIO()
    old = signal.signal(signal.SIGALRM, _on_alarm)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        signal.alarm(HANG_S)
        try:
            with _memory_guard(), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                try:
                    rc = cli_main(argv)
                except SystemExit as exc:               # argparse's usage errors: status 2
                    rc = exc.code
                except Exception:                       # noqa: BLE001 - recorded: the property fails on it
                    traceback.print_exc(file=err)
                    rc = 'exception'
        finally:
            signal.alarm(0)
            signal.signal(signal.SIGALRM, old)
    rw = [f'{w.filename}:{w.lineno}: {w.message}' for w in caught if issubclass(w.category, RuntimeWarning)]
    return Answer(argv, rc, out.getvalue(), err.getvalue(), rw)


def assert_clear(a: Answer):
    """Exit 0 or 2, no traceback, no unchecked-number warning; on 2 an error line that names something."""
    assert a.rc in (0, 2), a
    assert 'Traceback' not in a.err, a
    assert not a.runtime_warnings, a
    if a.rc == 2:
        assert a.subject, a


def run_subprocess(argv, limit_bytes=2 << 30, timeout=120) -> subprocess.CompletedProcess:
    """``tire-ride argv`` in a child with its address space limited (a runaway allocation fails fast)."""
    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (limit_bytes, limit_bytes))
    code = 'import sys; from ros2_tire_ride.cli import main; sys.exit(main(sys.argv[1:]))'
    return subprocess.run([sys.executable, '-c', code, *map(str, argv)], capture_output=True, text=True,
                          timeout=timeout, preexec_fn=limit, cwd=ROOT)


# ================================================================ 1. parameter files

BASE = yaml.safe_load(CONFIG.read_text())
ALL = '/**'
KNOWN = set(SPECS) | set(NODE_PARAMETERS)


def _flat(section: dict, prefix='') -> dict:
    out = {}
    for k, v in section.items():
        name = f'{prefix}.{k}' if prefix else str(k)
        if isinstance(v, dict):
            out.update(_flat(v, name))
        else:
            out[name] = v
    return out


#: dotted name -> the last section of config/ride.yaml that sets it (the one that wins)
HOLDER = {name: sec for sec, body in BASE.items() for name in _flat(body['ros__parameters'])}


def _put(body: dict, dotted: str, value):
    *path, leaf = dotted.split('.')
    for p in path:
        if not isinstance(body.get(p), dict):
            body[p] = {}
        body = body[p]
    body[leaf] = value


def mutated(changes: dict) -> dict:
    """config/ride.yaml with ``changes`` (dotted name -> value) in the section that holds each name."""
    doc = copy.deepcopy(BASE)
    for name, value in changes.items():
        _put(doc[HOLDER.get(name, ALL)]['ros__parameters'], name, value)
    return doc


class Files:
    """Parameter files written to one directory (hypothesis examples share the module's tmp dir)."""

    def __init__(self, root: Path):
        self.root, self.n = root, 0

    def write(self, content) -> Path:
        self.n += 1
        p = self.root / f'params_{self.n}.yaml'
        if isinstance(content, bytes):
            p.write_bytes(content)
        else:
            p.write_text(content if isinstance(content, str) else yaml.safe_dump(content, sort_keys=False))
        return p


@pytest.fixture(scope='module')
def files(tmp_path_factory):
    return Files(tmp_path_factory.mktemp('fuzz_params'))


#: parameters whose valid values change the cost of tire-ride comfort: kept within a factor 2 of the default
_NUMBER_SPECS = [n for n, s in SPECS.items() if not isinstance(s.default, (bool, str))]
_CHOICE_SPECS = [n for n, s in SPECS.items() if s.choices is not None]
_BOOL_SPECS = [n for n, s in SPECS.items() if isinstance(s.default, bool)]
_TEXT_SPECS = [n for n, s in SPECS.items() if isinstance(s.default, str) and s.choices is None]


def _is_int(spec) -> bool:
    return isinstance(spec.default, int) and not isinstance(spec.default, bool)


def _in_range(spec, v) -> bool:
    lo, hi = spec.minimum, spec.maximum
    if lo is not None and (v < lo or (spec.min_exclusive and v == lo)):
        return False
    return hi is None or v <= hi


@st.composite
def valid_value(draw, name):
    """A cheap valid value of ``name``: near the default (factor 0.5..2), an int for a float, a whole float
    for an int."""
    spec = SPECS[name]
    if isinstance(spec.default, bool):
        return draw(st.booleans())
    if spec.choices is not None:
        options = list(spec.choices)
        if name == 'road.model':              # one grammar: 'C' or 'iso8608:C', any case
            options += ['c', 'iso8608:B', 'ISO8608:h']
        return draw(st.sampled_from(options))
    if isinstance(spec.default, str):
        if name == 'road.events':
            return draw(st.sampled_from(['', 'bump@50:0.05:0.5', 'pothole@120:-0.04:0.8,step@300:0.02:1']))
        if name == 'road.profile_csv':
            return ''
        return draw(st.from_regex(r'[a-z][a-z_]{0,10}', fullmatch=True))
    if _is_int(spec):
        d = spec.default
        v = draw(st.integers(d - 3, d + 3) if d else st.integers(0, 3))
        assume(_in_range(spec, v))
        return float(v) if draw(st.booleans()) else v         # a whole float is a valid integer
    d = float(spec.default)
    if d == 0.0:
        lo = spec.minimum or 0.0
        v = draw(st.floats(lo, min(spec.maximum or lo + 1.0, lo + 1.0)))
    else:
        v = d * draw(st.floats(0.5, 2.0))
    assume(_in_range(spec, v))
    if abs(v) >= 10 and draw(st.booleans()):                    # an integer is a valid float
        v = int(round(v))
        assume(_in_range(spec, v))
    return v


_BAD_TEXT = ['abc', '', '12', 'true', '1e3', 'none', 'nan']
_TEXT = st.characters(blacklist_categories=('Cs',))


@st.composite
def invalid_value(draw, name):
    """(value, kind) refused for ``name``: kind 'range' (the message must give the range) or 'type'."""
    spec = SPECS[name]
    if isinstance(spec.default, bool):
        return draw(st.sampled_from([1, 0, 'true', 'yes', None, 1.0, [True]])), 'type'
    if spec.choices is not None:
        if name == 'road.model':
            v = draw(st.one_of(st.sampled_from(['Z', 'iso8608:', 'iso8608:Z', 'AA', 'thesis2', '']),
                               st.text(_TEXT, max_size=8).filter(lambda t: not _road_name_ok(t, True))))
        else:
            v = draw(st.one_of(st.text(_TEXT, max_size=8).filter(lambda t: t not in spec.choices), st.integers()))
        return v, 'range'
    if isinstance(spec.default, str):
        return draw(st.sampled_from([5, 1.5, True, [1, 2]])), 'type'
    lo, hi = spec.minimum, spec.maximum
    choices = []
    if lo is not None:
        choices += [lo if spec.min_exclusive else lo - max(1e-9, abs(lo) * 1e-6), lo - 1.0, -1e300]
    if hi is not None:
        choices += [hi * 1.5 + 1.0, 1e300]
    numeric = st.sampled_from(choices)
    nonfinite = st.sampled_from([math.nan, math.inf, -math.inf])
    options = [numeric.map(lambda v: (v, 'range'))]
    if not (_is_int(spec) and open_defect('int-nonfinite')):
        options.append(nonfinite.map(lambda v: (v, 'range')))
    options.append(st.sampled_from(_BAD_TEXT + [True, False, None, [1.0], [], 'inf']).map(lambda v: (v, 'type')))
    if _is_int(spec):
        base = spec.default
        options.append(st.just((base + 0.5, 'range')))               # not an integer
    return draw(st.one_of(options))


def _road_name_ok(text: str, allow_none: bool) -> bool:
    """The documented road-name grammar: thesis, A..H, iso8608:A..H (any case, spaces around), none."""
    t = str(text).strip()
    low = t.lower()
    if low == 'thesis' or (allow_none and low == 'none'):
        return True
    if low.startswith('iso8608:'):
        t = t[8:].strip()
    return len(t) == 1 and t.upper() in 'ABCDEFGH'


def _names_in_err(a: Answer, names) -> bool:
    return any(n in a.err for n in names)


@fuzz(25)
@given(changes=st.lists(st.sampled_from(sorted(SPECS)), min_size=1, max_size=3, unique=True)
       .flatmap(lambda ns: st.tuples(*[valid_value(n) for n in ns]).map(lambda vs: dict(zip(ns, vs)))))
def test_valid_mutations_are_taken(files, changes):
    """Values in range (an int for a float, a whole float for an int): read, and modes / comfort exit 0."""
    if 'road.model' in changes and open_defect('road-none-file'):
        changes['road.model'] = 'thesis' if changes['road.model'] == 'none' else changes['road.model']
    path = files.write(mutated(changes))
    pf = read_parameter_file(path)
    for name, value in changes.items():
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            assert pf.values[name] == value, (name, value, pf.values[name])
    a = run_cli(['modes', '--params', path, '--json'])
    assert_clear(a)
    assert a.rc == 0, a
    json.loads(a.out)
    a = run_cli(['comfort', '--params', path, '--duration', '1', '--settle', '0', '--json'])
    assert_clear(a)
    if changes.get('road.model') == 'none' and not changes.get('road.events'):   # flat, no events: refused
        assert a.rc == 2 and 'road.model' in a.err, a
    else:
        assert a.rc == 0, a
        json.loads(a.out)


@fuzz(40)
@given(data=st.data())
def test_invalid_values_are_refused_naming_the_parameter(files, data):
    name = data.draw(st.sampled_from(sorted(SPECS)), label='name')
    value, kind = data.draw(invalid_value(name), label='value')
    path = files.write(mutated({name: value}))
    with pytest.raises(ParameterError) as exc:
        read_parameter_file(path)
    msg = str(exc.value)
    assert name in msg, msg
    if kind == 'range':
        assert 'range' in msg or 'allowed' in msg, msg
    for argv in (['modes', '--params', path, '--json'],
                 ['comfort', '--params', path, '--duration', '1', '--settle', '0', '--json']):
        a = run_cli(argv)
        assert_clear(a)
        assert a.rc == 2 and name in a.err, a
        if kind == 'range':
            assert 'range' in a.err or 'allowed' in a.err, a


_EDIT_ALPHABET = 'abcdefghijklmnopqrstuvwxyz_'


@st.composite
def typo(draw, word: str) -> str:
    i = draw(st.integers(0, len(word) - 1))
    c = draw(st.sampled_from(_EDIT_ALPHABET))
    kind = draw(st.sampled_from(['delete', 'insert', 'substitute', 'transpose', 'case']))
    if kind == 'delete':
        out = word[:i] + word[i + 1:]
    elif kind == 'insert':
        out = word[:i] + c + word[i:]
    elif kind == 'substitute':
        out = word[:i] + c + word[i + 1:]
    elif kind == 'transpose':
        out = word[:i] + word[i + 1:i + 2] + word[i] + word[i + 2:] if i + 1 < len(word) else word + c
    else:
        out = word[:i] + word[i].swapcase() + word[i + 1:]
    assume(out and out != word)
    return out


def _descend(body: dict, path: list) -> dict:
    for p in path:
        body = body[p]
    return body


def _rename(body: dict, path: list, new: str):
    """Rename the key at ``path`` (a list of keys) to ``new``, keeping its value."""
    for p in path[:-1]:
        body = body[p]
    body[new] = body.pop(path[-1])


@fuzz(30)
@given(data=st.data())
def test_misspelled_keys_are_refused_with_the_closest_name(files, data):
    name = data.draw(st.sampled_from(sorted(HOLDER)), label='name')
    section = HOLDER[name]
    parts = name.split('.')
    i = data.draw(st.integers(0, len(parts) - 1), label='segment')
    new = data.draw(typo(parts[i]), label='typo')
    doc = copy.deepcopy(BASE)
    body = doc[section]['ros__parameters']
    assume(new not in _descend(body, parts[:i]))           # not an existing sibling
    _rename(body, parts[:i + 1], new)
    wrong = {n for n in _flat(body) if n.split('.')[:i + 1] == parts[:i] + [new]}
    assume(all(n not in KNOWN and not n.startswith('qos_overrides.') for n in wrong))
    path = files.write(doc)
    a = run_cli(['modes', '--params', path, '--json'])
    assert_clear(a)
    assert a.rc == 2 and 'unknown parameter' in a.err, a
    m = re.search(r': (\S+): unknown parameter(?:; did you mean (\S+?)\?)?', a.err)
    assert m and m.group(1) in wrong and str(path) in a.err, a
    reported, suggested = m.group(1), m.group(2)
    assert suggested in KNOWN, a                            # a one-edit typo always has a suggestion
    original = '.'.join(parts[:i] + [parts[i]] + reported.split('.')[i + 1:])
    if not open_defect('closest-name'):
        assert lev(reported, suggested) <= lev(reported, original), (a, original)
    else:
        assert lev(reported, suggested) <= lev(reported, original) + 1, (a, original)


@fuzz(15)
@given(data=st.data())
def test_unknown_keys_are_refused_naming_them(files, data):
    key = data.draw(st.from_regex(r'[a-z][a-z0-9_]{0,12}', fullmatch=True), label='key')
    section = data.draw(st.sampled_from(sorted(BASE)), label='section')
    where = data.draw(st.sampled_from(['', 'road', 'vehicle', 'model.x']), label='under')
    dotted = f'{where}.{key}' if where else key
    assume(dotted not in KNOWN and not dotted.startswith('qos_overrides') and where.split('.')[0] not in KNOWN)
    assume(not any(n.startswith(dotted + '.') for n in KNOWN))
    doc = copy.deepcopy(BASE)
    _put(doc[section]['ros__parameters'], dotted, data.draw(st.sampled_from([1, 'x', 2.5, None]), label='value'))
    path = files.write(doc)
    a = run_cli(['modes', '--params', path, '--json'])
    assert_clear(a)
    assert a.rc == 2 and f'{dotted}: unknown parameter' in a.err and str(path) in a.err, a


def _structures():
    """(label, file content, what the answer must be: 'ok', 'mapping', 'yaml' or a name the refusal gives)."""
    text = CONFIG.read_text()
    cases = [
        ('empty', '', 'ok'), ('newline', '\n', 'ok'), ('comment', '# nothing here\n', 'ok'), ('blank', '   \n', 'ok'),
        ('null', '~\n', 'ok'), ('list', '- 1\n- 2\n', 'mapping'), ('int', '42\n', 'mapping'),
        ('str', 'hello\n', 'mapping'), ('float', '1.5\n', 'mapping'), ('bool', 'true\n', 'mapping'),
        ('flow list', '[speed, 19.2]\n', 'mapping'),
        ('section scalar', 'vehicle: 5\n', 'vehicle'), ('section list', 'vehicle: [1, 2]\n', 'vehicle'),
        ('leaf moved', 'tire:\n  k: 18000\n', 'tire.k'),
        ('leaf nested', 'vehicle:\n  k:\n    value: 1\n', 'vehicle.k.value'),
        ('dotted key', 'vehicle.k: 20000\n', 'ok'), ('plain flat', 'speed: 10\nroad:\n  seed: 3\n', 'ok'),
        ('ros section in plain', 'foo:\n  ros__parameters:\n    vehicle:\n      k: 20000\n', 'ok'),
        ('bare ros__parameters', 'ros__parameters:\n  speed: 10\n', 'ros__parameters.speed'),
        ('tab', 'vehicle:\n\tk: 1\n', 'yaml'), ('unclosed', 'vehicle: [1, 2\n', 'yaml'),
        ('alias', 'vehicle: *nowhere\n', 'yaml'), ('bad indent', 'vehicle:\n  k: 1\n m_s: 2\n', 'yaml'),
        ('unhashable key', '? [a, b]\n: 1\n', 'yaml'), ('two docs', 'speed: 1\n---\nspeed: 2\n', 'yaml'),
        ('truncated config', text[:text.index('hybrid_model_node:') + 30], None),
        ('config + garbage', text + '\n  : : :\n', 'yaml'),
        ('config + tab', text.replace('    speed:', '\tspeed:', 1), 'yaml'),
    ]
    if not open_defect('ros-section-not-mapping'):
        cases += [('ros null', '/**:\n  ros__parameters:\n', 'ok'),
                  ('ros scalar', '/**:\n  ros__parameters: 5\n', 'ros__parameters'),
                  ('ros list', '/**:\n  ros__parameters: [1, 2]\n', 'ros__parameters')]
    if not open_defect('outside-sections-ignored'):
        cases += [('beside sections', text + 'spede: 3\n', 'spede'),
                  ('typo ros__parameters', text + 'extra:\n  ros_parameters:\n    speed: 3\n', 'extra')]
    if not open_defect('not-utf8'):
        cases += [('latin-1', 'speed: 19.2 # \xe9\n'.encode('latin-1'), 'file')]
    return cases


@pytest.mark.parametrize('label,content,want', _structures(), ids=[c[0] for c in _structures()])
def test_file_structure_gets_a_clear_answer(files, label, content, want):
    path = files.write(content)
    try:
        read_parameter_file(path)
        direct = None
    except ParameterError as exc:
        direct = str(exc)
    a = run_cli(['modes', '--params', path, '--json'])
    assert_clear(a)
    if want is None:
        return
    if want == 'ok':
        assert a.rc == 0 and direct is None, a
        return
    assert a.rc == 2 and direct is not None, a
    if want == 'mapping':
        assert str(path) in a.err and 'mapping' in a.err, a
    elif want == 'yaml':
        assert str(path) in a.err and 'YAML' in a.err, a
    elif want == 'file':
        assert str(path) in a.err, a
    else:
        assert want in a.err, a


@fuzz(10)
@given(data=st.data())
def test_random_corruptions_of_the_config_get_a_clear_answer(files, data):
    """Any cut, insertion or deletion of characters of config/ride.yaml: exit 0 or 2, named."""
    text = CONFIG.read_text()
    i = data.draw(st.integers(0, len(text)), label='at')
    op = data.draw(st.sampled_from(['cut', 'insert', 'delete']), label='op')
    if op == 'cut':
        text = text[:i]
    elif op == 'insert':
        text = text[:i] + data.draw(st.sampled_from([':', '\t', '[', '{', '- ', '"', "'", '&a', '*a', '!!', '\n  x:',
                                                     '%', ' : ', '\n']), label='what') + text[i:]
    else:
        text = text[:i] + text[i + data.draw(st.integers(1, 40), label='n'):]
    path = files.write(text)
    try:
        read_parameter_file(path)
    except ParameterError as exc:
        assert str(path) in str(exc) or any(n in str(exc) for n in SPECS), exc
    a = run_cli(['modes', '--params', path, '--json'])
    assert_clear(a)


def test_missing_file_and_directory_are_named(files):
    for p in (files.root / 'nope.yaml', files.root):
        a = run_cli(['modes', '--params', p, '--json'])
        assert_clear(a)
        assert a.rc == 2 and str(p) in a.err and 'cannot read parameter file' in a.err, a


# ---------------------------------------------------------------- 1b. minimal cases of the open defects

@pytest.mark.parametrize('value', ['.inf', '.nan', '-.inf'])
@known_defect('int-nonfinite')
def test_defect_int_parameter_nonfinite(files, value):
    path = files.write(f'model:\n  harmonics: {value}\n')
    a = run_cli(['modes', '--params', path, '--json'])
    assert_clear(a)
    assert a.rc == 2 and 'model.harmonics' in a.err and 'finite' in a.err, a


@known_defect('hub-mass-zero')
def test_defect_hub_mass_zero(files):
    path = files.write('vehicle:\n  m_w: 0\n')
    for argv in (['modes', '--params', path, '--json'],
                 ['comfort', '--params', path, '--duration', '1', '--settle', '0', '--json']):
        a = run_cli(argv)
        assert_clear(a)
        assert a.rc == 0 or 'vehicle.m_w' in a.err, a


@known_defect('road-synthesis-size')
def test_defect_road_synthesis_size(files):
    path = files.write('road:\n  length: 1000000.0\n  n_max: 1000.0\n')
    r = run_subprocess(['road', '--params', path, '--json'])
    assert r.returncode == 2 and 'Traceback' not in r.stderr, r.stderr[-2000:]
    assert 'road.n_max' in r.stderr or 'road.length' in r.stderr, r.stderr


@pytest.mark.parametrize('body', ['', ' 5', ' [1, 2]'])
@known_defect('ros-section-not-mapping')
def test_defect_ros_section_not_a_mapping(files, body):
    path = files.write(f'/**:\n  ros__parameters:{body}\n')
    a = run_cli(['modes', '--params', path, '--json'])
    assert_clear(a)
    assert a.rc == 0 or str(path) in a.err, a


@known_defect('not-utf8')
def test_defect_file_not_utf8(files):
    path = files.write('speed: 19.2 # \xe9\n'.encode('latin-1'))
    a = run_cli(['modes', '--params', path, '--json'])
    assert_clear(a)
    assert a.rc == 2 and str(path) in a.err, a


@known_defect('outside-sections-ignored')
def test_defect_keys_beside_the_node_sections(files):
    path = files.write('/**:\n  ros__parameters:\n    speed: 10.0\nspede: 3\n')
    a = run_cli(['modes', '--params', path, '--json'])
    assert_clear(a)
    assert a.rc == 2 and 'spede' in a.err, a


@known_defect('file-road-ignored')
def test_defect_file_road_events_ignored(files):
    path = files.write('road:\n  events: "garbage@@"\n')
    a = run_cli(['comfort', '--params', path, '--duration', '1', '--settle', '0', '--json'])
    assert_clear(a)
    assert a.rc == 2 and 'road.events' in a.err, a


@known_defect('road-none-file')
def test_defect_road_none_in_file_named_as_option(files):
    path = files.write('road:\n  model: none\n')
    a = run_cli(['comfort', '--params', path, '--duration', '1', '--settle', '0', '--json'])
    assert_clear(a)
    assert a.rc == 2 and 'road.model' in a.err, a


@known_defect('closest-name')
def test_defect_closest_name(files):
    path = files.write('road:\n  n_mai: 10.0\n')
    a = run_cli(['modes', '--params', path, '--json'])
    assert_clear(a)
    assert 'road.n_mai: unknown parameter; did you mean road.n_max?' in a.err, a


@pytest.mark.parametrize('how', ['file', 'option'])
@known_defect('huge-int-wording')
def test_defect_huge_integer_called_not_an_integer(files, how):
    if how == 'file':
        argv = ['modes', '--params', files.write('road:\n  seed: 99999999999999999999\n'), '--json']
    else:
        argv = ['road', '--seed', '99999999999999999999', '--length', '10', '--json']
    a = run_cli(argv)
    assert_clear(a)
    assert a.rc == 2 and 'seed' in a.err and 'range' in a.err and 'not an integer' not in a.err, a


# ================================================================ 2. CLI arguments

def _r(v) -> str:
    return repr(float(v)) if isinstance(v, float) else str(v)


NAN_INF = ['nan', 'inf', '-inf', 'NaN', '1e999']
NOT_A_NUMBER = ['abc', '', '1,5', '0x10', 'one', '5m']


@dataclass(frozen=True)
class Opt:
    """A command option: cheap valid values, and values its documented range / type refuses (None: no
    invalid value reaches the command, e.g. argparse choices)."""

    name: str
    good: object = None           # strategy of str
    bad: object = None            # strategy of str, or None
    flag: bool = False


def flag(name):
    return Opt(name, flag=True)


def choice(name, values):
    return Opt(name, st.sampled_from(values), st.sampled_from(['', 'bogus']))


def ints(name, good_lo, good_hi, lo=None, hi=None):
    """Cheap valid ints good_lo..good_hi; invalid: outside lo..hi (the documented range), or not ints."""
    bad = [str(v) for v in (-1, -(2 ** 63), 2 ** 63, 10 ** 30, 10 ** 6) if (lo is not None and v < lo)
           or (hi is not None and v > hi)] + ['1.5', 'abc', '', 'nan', '1e3']
    if lo is not None:
        bad.append(str(lo - 1))
    if hi is not None:
        bad.append(str(hi + 1))
    return Opt(name, st.integers(good_lo, good_hi).map(str), st.sampled_from(bad))


def floats(name, good_lo, good_hi, lo=None, hi=None, lo_open=True, nonfinite=True):
    """Cheap valid floats in [good_lo, good_hi]; invalid: NaN / inf, text, outside the documented (lo, hi]."""
    bad = (NAN_INF if nonfinite else []) + NOT_A_NUMBER
    if lo is not None:
        bad += [_r(lo - 1.0), _r(-1e300)] + ([_r(lo)] if lo_open else [])
    if hi is not None:
        bad += [_r(hi * 2 + 1.0), _r(1e300)]
    good = st.floats(good_lo, good_hi, allow_nan=False, allow_infinity=False).map(_r)
    return Opt(name, good, st.sampled_from(bad))


def float_list(name, good_lo, good_hi, lo=None, hi=None, lo_open=False, max_size=3):
    item = st.floats(good_lo, good_hi, allow_nan=False, allow_infinity=False).map(_r)
    good = st.lists(item, min_size=1, max_size=max_size).map(','.join)
    bad_item = st.sampled_from(NAN_INF + ['abc'] + ([_r(lo - 1.0)] + ([_r(lo)] if lo_open else []) if lo is not None
                                                    else []) + ([_r(hi + 1.0), '1e300'] if hi is not None else []))
    bad = st.one_of(st.sampled_from(['', ',', ' , ']),
                    st.tuples(st.lists(item, max_size=2), bad_item).map(lambda t: ','.join(t[0] + [t[1]])))
    return Opt(name, good, bad)


def road_opt(allow_none=True):
    good = ['thesis', 'A', 'C', 'H', 'iso8608:C', 'c', 'ISO8608:b', ' B ', 'Thesis'] + (['none'] if allow_none else [])
    bad = st.one_of(st.sampled_from(['Z', 'iso8608:', 'iso8608:Z', 'AA', 'I', '', 'iso8608', 'thesis:C']
                                    + ([] if allow_none else ['none'])),
                    st.text(_TEXT, max_size=6).filter(lambda t: not _road_name_ok(t, allow_none)))
    return Opt('--road', st.sampled_from(good), bad)


KINDS = ('bump', 'pothole', 'cleat', 'step')


@st.composite
def event_item(draw):
    kind = draw(st.sampled_from(KINDS))
    pos = draw(st.floats(-50, 500, allow_nan=False))
    length = draw(st.floats(0.01, 20))
    if kind == 'pothole':
        h = -draw(st.floats(0.001, 0.3))
    elif kind == 'cleat':
        h = draw(st.floats(0.001, 0.3))
    else:
        h = draw(st.floats(0.001, 0.3)) * draw(st.sampled_from([1, -1]))
    fields = [_r(pos), _r(h), _r(length)]
    if kind in ('pothole', 'cleat') and draw(st.booleans()):
        fields.append(_r(length / 2 * draw(st.floats(0.05, 0.95))))
    return f'{kind}@' + ':'.join(fields)


@st.composite
def bad_event_item(draw):
    good = draw(event_item())
    kind, rest = good.split('@')
    fields = rest.split(':')
    how = draw(st.sampled_from(['kind', 'few', 'many', 'at', 'nonfinite', 'text', 'height0', 'height', 'length0',
                                'length', 'ramp', 'sign'] + ([] if open_defect('event-extremes')
                                                                     else ['far', 'tiny'])))
    if how == 'kind':
        return draw(st.sampled_from(['pothol', 'bumpp', 'hole', '', 'BUMPY'])) + '@' + rest
    if how == 'few':
        return f'{kind}@' + ':'.join(fields[:2])
    if how == 'many':
        return f'{kind}@' + ':'.join(fields + ['0.1', '0.1'][:5 - len(fields)])
    if how == 'at':
        return draw(st.sampled_from([good.replace('@', '@@'), good.replace('@', ''), '@' + rest, kind + '@']))
    i = draw(st.integers(0, len(fields) - 1))
    if how == 'nonfinite':
        fields[i] = draw(st.sampled_from(['nan', 'inf', '-inf']))
    elif how == 'text':
        fields[i] = draw(st.sampled_from(['abc', '', '1e', '--']))
    elif how == 'height0':
        fields[1] = '0'
    elif how == 'height':
        fields[1] = draw(st.sampled_from(['1.5', '-2', '1e300']))
    elif how == 'length0':
        fields[2] = draw(st.sampled_from(['0', '-1', '-1e300']))
    elif how == 'length':
        fields[2] = draw(st.sampled_from(['1e4', '1e300']))
    elif how == 'ramp':
        return f'{kind}@' + ':'.join(fields[:3] + [draw(st.sampled_from(['0', '-0.1', '1e3']))])
    elif how == 'sign':
        return 'pothole@' + ':'.join([fields[0], '0.05', fields[2]])
    elif how == 'far':
        fields[0] = '1e300'
    elif how == 'tiny':
        fields[2] = '1e-300'
    return f'{kind}@' + ':'.join(fields)


def events_opt():
    good = st.lists(event_item(), min_size=1, max_size=3).map(','.join)
    bad = st.one_of(st.tuples(st.lists(event_item(), max_size=2), bad_event_item())
                    .map(lambda t: ','.join(t[0] + [t[1]])), st.sampled_from([',', ',,', '@@', 'bump@1:0.1:1,']))
    return Opt('--events', good, bad)


def omega_bar(name, lo_open=False, good_lo=0.0, good_hi=150.0, crit=1996.9):
    """--omega-bar of the thesis tire: valid [0, critical) rad/s (response: > 0)."""
    bad = NAN_INF + NOT_A_NUMBER + ['-1.0', '-1e300', _r(crit + 1.0), '1e300'] + (['0'] if lo_open else [])
    return Opt(name, st.floats(good_lo, good_hi, allow_nan=False).map(_r), st.sampled_from(bad))


def missing_path(suffix=''):
    return st.from_regex(r'[a-z0-9_]{1,10}', fullmatch=True).map(lambda s: f'/nonexistent_fuzz_dir/{s}{suffix}')


PARAMS = Opt('--params', st.just(str(ROOT / 'config' / 'thesis.yaml')), missing_path('.yaml'))
COMMON = [PARAMS, flag('--strict')]
ROAD_OPTS = [road_opt(), ints('--seed', 0, 50, 0, 2 ** 31 - 1), events_opt(),
             Opt('--profile', None, missing_path('.csv')),
             choice('--profile-mode', ['stop', 'loop']), choice('--interpolation', ['spline', 'pchip'])]
METHODS = ['galerkin', 'exact', 'fem']
AXIAL = ['printed', 'consistent']


@dataclass(frozen=True)
class Command:
    prefix: tuple                 # argv before the options
    opts: tuple
    always: frozenset = frozenset()   # options always given (required, or the ones that set the cost)
    examples: int = 10
    positional: object = None     # strategy of the positional argument


def cmd(prefix, opts, always=(), examples=10, positional=None):
    return Command(tuple(prefix), tuple(opts), frozenset(always), examples, positional)


def _plot(fig, opts, always=(), examples=6):
    bad_out = Opt('--out', None, st.sampled_from(['/tmp/x.txt', '/nonexistent/x.png', '/tmp', 'x.jpeg']))
    return cmd(['plot', fig, '--json'], [*COMMON, bad_out, ints('--dpi', 10, 1200, 10, 1200), *opts], always, examples)


COMMANDS = {
    'ring': cmd(['ring'], [*COMMON, flag('--json'), omega_bar('--omega-bar'), choice('--frame', ['rotating',
                                                                                                 'non-rotating']),
                           ints('--n', 0, 200, 0, 10000)], ['--n'], 15),
    'modes': cmd(['modes', '--json'], [*COMMON, choice('--method', METHODS), ints('--harmonics', 0, 12, 0, 60),
                                       ints('--elements', 12, 60, 12, 4000),
                                       choice('--static-relation', ['consistent', 'printed']),
                                       omega_bar('--omega-bar'), flag('--damped'), flag('--shapes'),
                                       ints('--shape-modes', 1, 6, 1, 30), ints('--points', 3, 400, 3, 100001)],
                 examples=20),
    'compare': cmd(['compare', '--json'], [*COMMON, omega_bar('--omega-bar'), ints('--harmonics', 1, 12, 1, 200),
                                           ints('--elements', 12, 48, 12, 4000), ints('--modes', 1, 11, 1, 30),
                                           choice('--axial-jump', AXIAL)], ['--harmonics', '--elements'], 10),
    'shapes': cmd(['shapes', '--json'], [*COMMON, choice('--method', METHODS), omega_bar('--omega-bar'),
                                         ints('--harmonics', 1, 12, 1, 200), ints('--elements', 12, 48, 12, 4000),
                                         ints('--modes', 1, 6, 1, 30), ints('--points', 3, 400, 3, 100001),
                                         choice('--axial-jump', AXIAL)], examples=12),
    'response': cmd(['response', '--json'], [*COMMON, choice('--model', ['hybrid', '2dof']),
                                             omega_bar('--omega-bar', lo_open=True, good_lo=5.0),
                                             choice('--convention', ['thesis', 'physical']), road_opt(False),
                                             ints('--harmonics', 0, 6, 0, 60)]
                    + ([] if open_defect('response-band') else
                       [floats('--f-min', 0.01, 1.0, 0.0, None), floats('--f-max', 20.0, 200.0, 0.0, None)]),
                    ['--omega-bar', '--harmonics'], 10),
    'weighting': cmd(['weighting', '--json'],
                     [*COMMON, Opt('--name', st.sampled_from(['Wk', 'Wd', 'wk', 'WD']),
                                   st.sampled_from(['Wx', '', 'W', 'Wkk', 'Wc '])),
                      float_list('--frequencies', 0.0, 1e4 if open_defect('weighting-huge-frequency') else 1e300,
                                 0.0, None, max_size=4),
                      flag('--digital'),
                      floats('--sample-rate', 10.0, 1e5 if open_defect('weighting-high-rate') else 1e12, 10.0,
                             None, lo_open=False)], ['--name', '--frequencies'], 15),
    'comfort': cmd(['comfort', '--json'], [*COMMON, floats('--speed', 1.0, 40.0, 0.0, 100.0), *ROAD_OPTS,
                                           floats('--duration', 0.05, 1.0, 0.0, 3600.0),
                                           floats('--settle', 0.0, 0.5, 0.0, 600.0, lo_open=False)],
                   ['--duration', '--settle'], 8),
    'road': cmd(['road', '--json'], [*COMMON, *ROAD_OPTS,
                                     floats('--start', -100.0, 1e4, nonfinite=not open_defect('start-unchecked')),
                                     floats('--length', 1.0, 500.0, 0.0, 1e6), floats('--dx', 0.01, 1.0, 0.0, 1e3),
                                     Opt('--out', None, st.sampled_from(['/tmp/x.txt', '/nonexistent/x.png', '/tmp']))],
                examples=8),
    'iri': cmd(['iri', '--json'], [*COMMON, *ROAD_OPTS,
                                   floats('--segment', 1.0, 1e5, 0.0, 1e5),
                                   floats('--start', -100.0, 1e4, nonfinite=not open_defect('start-unchecked')),
                                   floats('--length', 1.0, 2000.0, 0.0, 1e6), floats('--dx', 0.005, 1.0, 0.0, 1.0)],
               examples=8),
    'plot ring-bifurcation': _plot('ring-bifurcation', [
        float_list('--omega-bars', 0.0, 150.0, 0.0, 1996.9), ints('--max-n', 0, 12, 0, 40),
        floats('--split', 0.0, 5000.0, nonfinite=not open_defect('ignored-invalid-options'))], ['--omega-bars']),
    'plot galerkin-convergence': _plot('galerkin-convergence', [
        omega_bar('--omega-bar'), ints('--max-harmonics', 1, 8, 1, 100), ints('--modes', 1, 8, 1, 30),
        choice('--reference', ['exact', 'last']), choice('--axial-jump', AXIAL)], ['--max-harmonics']),
    'plot campbell': _plot('campbell', [
        choice('--method', METHODS), float_list('--omega-bars', 0.0, 150.0, 0.0, 1996.9, max_size=2),
        ints('--modes', 1, 8, 1, 30), ints('--harmonics', 1, 8, 1, 200), ints('--elements', 12, 36, 12, 4000),
        choice('--axial-jump', AXIAL)], ['--omega-bars', '--harmonics', '--elements']),
    'plot method-comparison': _plot('method-comparison', [
        float_list('--omega-bars', 0.0, 150.0, 0.0, 1996.9, max_size=2), ints('--modes', 1, 6, 1, 30),
        ints('--harmonics', 1, 8, 1, 200), ints('--elements', 12, 36, 12, 4000), choice('--axial-jump', AXIAL)],
        ['--omega-bars', '--harmonics', '--elements']),
    'plot mode-shapes': _plot('mode-shapes', [
        choice('--method', METHODS), omega_bar('--omega-bar'), ints('--modes', 1, 4, 1, 12),
        ints('--harmonics', 1, 8, 1, 200), ints('--elements', 12, 36, 12, 4000), choice('--axial-jump', AXIAL)],
        ['--harmonics', '--elements']),
    'plot response-psd': _plot('response-psd', [
        choice('--signal', ['T_z', 'T_x', 'Z_u', 'X_u', 'Z_s', 'a_s', 'hub', 'Z_r']),
        choice('--units', ['rad/s', 'Hz']),
        float_list('--omega-bars', 5.0, 150.0, 0.0, 1996.9, lo_open=True, max_size=2),
        choice('--convention', ['physical', 'thesis']), floats('--eta', 0.0, 0.01, 0.0, 0.01, lo_open=False),
        ints('--harmonics', 1, 6, 1, 200), road_opt(False), ints('--points', 50, 300, 50, 200000)],
        ['--omega-bars', '--harmonics', '--points']),
    'plot roughness': _plot('roughness', [
        *ROAD_OPTS, floats('--segment', 1.0, 1e5, 0.0, 1e5),
        floats('--start', -100.0, 1e4, nonfinite=not open_defect('start-unchecked')),
        floats('--length', 1.0, 2000.0, 0.0, 1e6), floats('--dx', 0.005, 1.0, 0.0, 1.0)], ['--length']),
    'plot comfort-spectra': _plot('comfort-spectra', [
        float_list('--speeds', 1.0, 40.0, 0.0, None, lo_open=True, max_size=2),
        floats('--eta', 0.0, 0.01, 0.0, 0.01, lo_open=False), road_opt(False)], ['--speeds']),
    'bag info': cmd(['bag', 'info'], [flag('--json'), flag('--verify')], examples=8,           # (no --params)
                    positional=st.one_of(missing_path(), missing_path('.mcap'), missing_path('.db3'),
                                         missing_path('.yaml'))),
}


@st.composite
def command_line(draw, name):
    """(argv, bad options): options picked at random with valid and cheap values, and then none, one or
    several of them (and always-invalid ones such as a missing --profile) given an invalid value."""
    spec = COMMANDS[name]
    mode = draw(st.sampled_from(['valid', 'valid', 'one bad', 'one bad', 'several bad']))
    picked = [o for o in spec.opts if o.name in spec.always or draw(st.integers(0, 2)) == 0]
    if mode == 'valid':
        picked = [o for o in picked if o.good is not None or o.flag]
    can_be_bad = [o.name for o in picked if o.bad is not None]
    if mode == 'one bad' and can_be_bad:
        bad = {draw(st.sampled_from(can_be_bad))}
    elif mode == 'several bad':
        bad = {n for n in can_be_bad if draw(st.booleans())}
    else:
        bad = set()
    argv = list(spec.prefix)
    for o in picked:
        if o.flag:
            argv.append(o.name)
            continue
        if o.good is None and o.name not in bad:
            continue
        argv.append(f'{o.name}={draw(o.bad if o.name in bad else o.good)}')
    if mode == 'valid':
        argv = coherent(name, argv)
    if spec.positional is not None:
        argv.append(draw(spec.positional))
    return argv, bad


def coherent(name, argv):
    """A valid command line made consistent: the options of one --method only (modes, shapes), --damped
    with galerkin and without --shapes."""
    if name not in ('modes', 'shapes'):
        return argv
    g = _given(argv)
    method = g.get('--method', 'galerkin' if name == 'modes' else 'exact')
    drop = set()
    if method != 'galerkin':
        drop |= {'--harmonics', '--damped'}
    if method != 'fem':
        drop |= {'--elements', '--static-relation'}
    if '--damped' in argv and method == 'galerkin':
        drop.add('--shapes')
    return [a for a in argv if a.split('=', 1)[0] not in drop]


def _option_names(name) -> set:
    return {o.name for o in COMMANDS[name].opts}


def _given(argv) -> dict:
    return dict(a.split('=', 1) for a in argv if a.startswith('--') and '=' in a)


def _known_taken(name, argv, bad) -> bool:
    """An invalid value an open defect takes silently ('ignored-invalid-options', 'params-ignored')."""
    g, flags = _given(argv), set(argv)
    known = set()
    if open_defect('ignored-invalid-options'):
        if name == 'modes' and '--shapes' not in flags:
            known |= {'--shape-modes', '--points'}
        if name == 'weighting' and '--digital' not in flags:
            known.add('--sample-rate')
        if name == 'response' and g.get('--convention') == 'thesis':
            known |= {'--f-min', '--f-max'}
    if open_defect('params-ignored') and name == 'weighting':
        known.add('--params')
    return bad <= known


def _subject_ok(name, a: Answer, bad: set) -> bool:
    """The refusal names an option of the command (given, or the one whose derived default is refused), the
    parameter file or a parameter, or the path given."""
    s = a.subject
    names = _option_names(name) | {'--params', '--json', '--strict'}
    if open_defect('omega-bar-name') and name.split()[0] in ('ring', 'modes', 'response'):
        names.add('omega_bar')
    if s in names or s in SPECS:
        return True
    return s is not None and (s.startswith('/') or any(s in v for v in _given(a.argv).values())
                              or s in a.argv)


def _check_command(name, argv, bad):
    a = run_cli(argv)
    assert_clear(a)
    if a.rc == 0:
        assert not bad or _known_taken(name, argv, bad), (f'invalid {sorted(bad)} taken', a)
        if '--json' in argv:
            json.loads(a.out.splitlines()[-1] if a.out.strip() else 'null')
    else:
        assert _subject_ok(name, a, bad), a
        if len(bad) == 1 and a.subject in _option_names(name):
            # one invalid value: the refusal is about it (or about a combination involving a given option)
            assert a.subject in _given(argv) or a.subject in argv, a
    return a


@pytest.mark.parametrize('name', sorted(COMMANDS))
def test_cli_arguments_get_a_clear_answer(name):
    @fuzz(COMMANDS[name].examples)
    @given(case=command_line(name))
    def check(case):
        argv, bad = case
        _check_command(name, argv, bad)
    check()


@pytest.mark.parametrize('argv,option', [
    (['modes', '--harmonics', '61'], '--harmonics'), (['modes', '--method', 'fem', '--elements', '4001'], '--elements'),
    (['modes', '--method', 'fem', '--elements', '11'], '--elements'), (['modes', '--harmonics', '-1'], '--harmonics'),
    (['ring', '--n', '10001'], '--n'), (['ring'], '--n'), (['ring', '--n', 'abc'], '--n'),
    (['compare', '--harmonics', '201'], '--harmonics'), (['comfort', '--duration', '3601'], '--duration'),
    (['comfort', '--duration', 'nan'], '--duration'), (['comfort', '--speed', 'inf'], '--speed'),
    (['road', '--length', '1e7'], '--length'), (['iri', '--length', '1e6'], '--length'),
    (['weighting', '--name', 'Wk', '--frequencies', '1', '--digital', '--sample-rate', '5'], '--sample-rate'),
    (['plot', 'campbell', '--json', '--omega-bars', '0', '--harmonics', '500'], '--harmonics'),
    (['plot', 'response-psd', '--json', '--points', '10'], '--points'),
])
def test_work_limits_are_refused_naming_the_option(argv, option):
    """The limits that keep a run short are refusals that name the option (never a long run)."""
    a = run_cli(argv)
    assert_clear(a)
    assert a.rc == 2 and a.subject == option, a


# ---------------------------------------------------------------- 2b. minimal cases of the open defects

@pytest.mark.parametrize('argv,option', [
    (['response', '--omega-bar', '60', '--model', '2dof', '--f-min', '-1', '--json'], '--f-min'),
    (['response', '--omega-bar', '60', '--model', '2dof', '--f-min', 'nan', '--json'], '--f-min'),
    (['response', '--omega-bar', '60', '--model', '2dof', '--f-min', '10', '--f-max', '1', '--json'], '--f-'),
])
@known_defect('response-band')
def test_defect_response_band_unchecked(argv, option):
    a = run_cli(argv)
    assert_clear(a)
    assert a.rc == 2 and option in a.err, a


@pytest.mark.parametrize('argv', [
    ['iri', '--road', 'none', '--events', 'bump@5:0.05:0.5', '--segment', '1e-9', '--json'],
    ['plot', 'roughness', '--road', 'none', '--events', 'bump@5:0.05:0.5', '--segment', '1e-9', '--json'],
])
@known_defect('segment-size')
def test_defect_tiny_iri_segment(argv):
    r = run_subprocess(argv)
    assert r.returncode == 2 and 'Traceback' not in r.stderr and '--segment' in r.stderr, r.stderr[-2000:]


@pytest.mark.parametrize('argv', [
    ['iri', '--road', 'none', '--events', 'bump@5:0.05:0.5', '--start', 'nan', '--json'],
    ['iri', '--road', 'none', '--events', 'bump@5:0.05:0.5', '--start', 'inf', '--json'],
    ['plot', 'roughness', '--road', 'none', '--events', 'bump@5:0.05:0.5', '--start', 'nan', '--json'],
    ['road', '--start', 'nan', '--length', '10', '--json'],
    ['road', '--start', 'inf', '--length', '10', '--json'],
])
@known_defect('start-unchecked')
def test_defect_start_unchecked(argv):
    a = run_cli(argv)
    assert_clear(a)
    assert a.rc == 2 and a.subject == '--start', a


@known_defect('weighting-huge-frequency')
def test_defect_weighting_huge_frequency():
    a = run_cli(['weighting', '--name', 'Wk', '--frequencies', '1e200', '--json'])
    assert_clear(a)
    if a.rc == 0:
        assert all(m is not None and math.isfinite(m) for m in json.loads(a.out)['magnitude']), a
    else:
        assert a.subject == '--frequencies', a


@known_defect('weighting-high-rate')
def test_defect_weighting_high_sample_rate():
    r = run_subprocess(['weighting', '--name', 'Wk', '--frequencies', '1', '--digital', '--sample-rate', '1e8',
                        '--json'])
    assert r.returncode in (0, 2) and 'Traceback' not in r.stderr and 'RuntimeWarning' not in r.stderr, r.stderr
    if r.returncode == 0:
        json.loads(r.stdout)
    else:
        assert r.stdout == '' and '--sample-rate' in r.stderr and ('range' in r.stderr or 'allowed' in r.stderr), \
            (r.stdout, r.stderr)


@pytest.mark.parametrize('argv', [
    ['ring', '--n', '2', '--omega-bar', 'nan', '--json'], ['modes', '--omega-bar=-1', '--json'],
    ['response', '--omega-bar', 'nan', '--json'], ['modes', '--omega-bar', '5000', '--json'],
])
@known_defect('omega-bar-name')
def test_defect_omega_bar_named_as_the_attribute(argv):
    a = run_cli(argv)
    assert_clear(a)
    assert a.rc == 2 and a.subject == '--omega-bar', a


@pytest.mark.parametrize('argv,option', [
    (['plot', 'ring-bifurcation', '--json', '--split', 'nan'], '--split'),
    (['modes', '--shape-modes', '0', '--json'], '--shape-modes'),
    (['modes', '--points', '0', '--json'], '--points'),
    (['weighting', '--name', 'Wk', '--frequencies', '1', '--sample-rate', 'nan', '--json'], '--sample-rate'),
    (['response', '--omega-bar', '60', '--convention', 'thesis', '--harmonics', '2', '--f-min', 'nan', '--json'],
     '--f-min'),
])
@known_defect('ignored-invalid-options')
def test_defect_invalid_values_taken_silently(argv, option):
    a = run_cli(argv)
    assert_clear(a)
    assert a.rc == 2 and option in a.err, a


@known_defect('params-ignored')
def test_defect_weighting_ignores_params(files):
    a = run_cli(['weighting', '--name', 'Wk', '--frequencies', '1', '--params', files.root / 'nope.yaml', '--json'])
    assert_clear(a)
    assert a.rc == 2 and 'nope.yaml' in a.err, a


@pytest.mark.parametrize('argv', [
    ['road', '--road', 'none', '--events', 'bump@1e300:0.05:0.5', '--json'],
    ['iri', '--road', 'none', '--events', 'bump@1e300:0.05:0.5', '--json'],
])
@known_defect('event-extremes')
def test_defect_far_event_named_elsewhere(argv):
    a = run_cli(argv)
    assert_clear(a)
    assert a.rc == 0 or a.subject == '--events', a


# ================================================================ 3. road messages to a node in a real process

SPEED = 19.2
PERIOD = 1e-3
BLOCK = 5
MS = 1_000_000
REFUSED_SPEEDS = (-5.0, 700.0, 1e300)          # finite, refused (negative, above the ring's critical speed)
LOSS = ('lost', 'dropped_nonfinite', 'dropped_backwards', 'dropped_malformed', 'gaps', 'resets')
SEQ_MAX = 2 ** 64 - 1


class Stream:
    """The test's side of road/profile: the valid clock and sequence, and the node's expected counters."""

    def __init__(self):
        self.clock = 5_000_000_000           # next valid stamp, ns
        self.t_max = self.clock              # latest sample stamp sent
        self.seq_next = None                 # what the node expects next (its _seq_next)
        self.seq_prev = 0
        self.sent = 0
        self.lost = 0
        self.nonfinite = 0
        self.malformed = 0

    def account(self, m):
        """Mirror of the documented counters for message ``m``: messages, lost (sequence), non-finite, and
        the samples of malformed blocks (refused whole: lengths differ, sample period out of range)."""
        n = len(m.elevation)
        self.sent += 1
        if self.seq_next is not None and m.sequence > self.seq_next:
            self.lost += m.sequence - self.seq_next
        self.seq_prev, self.seq_next = m.sequence, m.sequence + n
        if _malformed(m.sample_period, n, len(m.elevation_rate), len(m.distance)):
            self.malformed += n
        elif n:
            if not math.isfinite(m.speed):
                self.nonfinite += n
            else:
                z, zd = np.asarray(m.elevation), np.asarray(m.elevation_rate)
                self.nonfinite += int(np.count_nonzero(~(np.isfinite(z) & np.isfinite(zd))))

    def next_seq(self):
        s = self.seq_next or 0
        return s if s <= SEQ_MAX else 0


def _malformed(period, n, n_rate, n_dist=0) -> bool:
    """A block the node refuses whole (RoadProfile.msg: one length, sample_period > 0; not beyond the limit;
    the distance, which the model does not need, empty or of the same length)."""
    from ros2_tire_ride.model.integrator import MAX_SAMPLE_PERIOD_S
    return n != n_rate or (n_dist != 0 and n_dist != n) or not 0.0 < period <= MAX_SAMPLE_PERIOD_S


def road_profile(t_ns, period, seq, speed, z, zd, dist=()):
    from ros2_tire_ride_msgs.msg import RoadProfile
    m = RoadProfile()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(int(t_ns), 1_000_000_000)
    m.sample_period, m.sequence, m.speed = float(period), int(seq), float(speed)
    m.elevation = np.asarray(z, float)
    m.elevation_rate = np.asarray(zd, float)
    m.distance = np.asarray(dist, float)
    return m


_SAMPLE = st.one_of(st.floats(-0.05, 0.05), st.floats(-0.05, 0.05), st.floats(-0.05, 0.05),
                    st.sampled_from([math.nan, math.inf, -math.inf, 1e300, -1e300, 5.0, 0.0]))


@st.composite
def road_block(draw, s: Stream):
    """One RoadProfile for stream ``s``, and what is odd about it (labels)."""
    odd = set()
    speed = draw(st.one_of(st.just(SPEED), st.just(SPEED), st.just(SPEED), st.sampled_from([SPEED + 0.05, 0.0, 25.0]),
                           st.sampled_from(REFUSED_SPEEDS), st.sampled_from([math.nan, math.inf, -math.inf])))
    n = draw(st.one_of(st.just(BLOCK), st.just(BLOCK), st.integers(0, 12)))
    if n == 0:
        odd.add('empty')
    smooth = draw(st.integers(0, 2)) > 0
    def arr(k):
        if smooth:
            return [0.01 * math.sin(0.1 * i) for i in range(k)]
        return draw(st.lists(_SAMPLE, min_size=k, max_size=k))
    z = arr(n)
    n_rate = n
    if not open_defect('node-length-mismatch') and draw(st.integers(0, 5)) == 0:
        n_rate = draw(st.integers(0, 12))
        if n_rate != n:
            odd.add('length mismatch')
    zd = arr(n_rate)
    if not smooth:
        odd.add('samples')
    usable = 0 if not math.isfinite(speed) else int(np.count_nonzero(np.isfinite(z[:n_rate]) & np.isfinite(zd[:n])))
    dist = draw(st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=12))
    if speed != SPEED:
        odd.add(f'speed {speed:g}')
    periods = [0.0, -PERIOD, 1e-300, 2.0, 10.0] + ([] if open_defect('node-period-nonfinite')
                                                   else [math.nan, math.inf, -math.inf, 1e300])
    period = draw(st.one_of(st.just(PERIOD), st.just(PERIOD), st.just(PERIOD), st.sampled_from([5e-4, 2e-3]),
                            st.sampled_from(periods)))
    if _malformed(period, n, n_rate, len(dist)):
        usable = 0              # refused whole: its stamps and samples change nothing
        if n:
            odd.add(f'malformed (period {period:g})')
    if period not in (PERIOD, 5e-4, 2e-3) and usable >= 2:
        odd.add('period')       # (a block of one usable sample has no period)
    stamp = draw(st.sampled_from(['next'] * 6 + ['repeat', 'back', 'far back', 'jump', 'negative', 'huge']))
    t = {'next': s.clock, 'repeat': s.clock - BLOCK * MS, 'back': s.clock - 3 * MS, 'far back': s.clock - 5_000 * MS,
         'jump': s.clock + 3_000 * MS, 'negative': -5_000 * MS, 'huge': (2 ** 30) * 1_000_000_000}[stamp]
    if stamp != 'next' and usable >= 1:
        odd.add(f'stamp {stamp}')
    which = draw(st.sampled_from(['next'] * 6 + ['repeat', 'jump', 'zero', 'max']))
    seq = {'next': s.next_seq(), 'repeat': s.seq_prev, 'jump': min(SEQ_MAX, s.next_seq() + 17), 'zero': 0,
           'max': SEQ_MAX}[which]
    if which != 'next':
        odd.add(f'sequence {which}')
    m = road_profile(t, period, seq, speed, z, zd, dist)
    if stamp == 'next' and period in (PERIOD, 5e-4, 2e-3) and n:
        s.clock = t + round(n * period * 1e9)
    if n and math.isfinite(period) and abs(period) < 1e6:
        s.t_max = max(s.t_max, t, t + round((n - 1) * period * 1e9))
    return m, odd


class NodeUnderFuzz:
    """hybrid_model_node in its own process and a probe: publishes blocks, reads /diagnostics and ride/state.

    Each instance renames the node and puts its topics in a namespace of their own, so a node of one
    test never takes the blocks of another (nor are their /diagnostics statuses mixed up)."""

    count = 0

    def __init__(self):
        from diagnostic_msgs.msg import DiagnosticArray

        from ros2_tire_ride.nodes.common import ROAD_TOPIC, STATE_TOPIC, STREAM_QOS
        from ros2_tire_ride_msgs.msg import RideState, RoadProfile

        from ros_helpers import NodeProcess, Probe
        NodeUnderFuzz.count += 1
        self.name = f'fuzz_model_{os.getpid()}_{NodeUnderFuzz.count}'
        ns = f'/{self.name}'
        self.proc = NodeProcess('hybrid_model_node', '-r', f'__node:={self.name}', '-r', f'__ns:={ns}')
        self.probe = Probe(f'{self.name}_probe')
        node = self.probe.node
        self.pub = node.create_publisher(RoadProfile, f'{ns}/{ROAD_TOPIC}', STREAM_QOS)
        self.states, self.diags = [], []
        node.create_subscription(RideState, f'{ns}/{STATE_TOPIC}', self.states.append, STREAM_QOS)
        node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 10)
        self.stream = Stream()
        assert self.probe.spin_until(lambda: self.pub.get_subscription_count() > 0 and self.diags, 60.0), \
            self.proc.output()

    def _on_diagnostics(self, arr):
        for st_ in arr.status:
            if st_.name == f'{self.name}: road input':
                self.diags[:] = [{kv.key: kv.value for kv in st_.values}]

    def publish(self, m):
        self.stream.account(m)
        self.pub.publish(m)

    def counters(self) -> dict:
        return dict(self.diags[-1]) if self.diags else {}

    def settled(self, timeout=60.0) -> dict:
        """The counters once the node has taken every block sent (or it died)."""
        ok = self.probe.spin_until(lambda: not self.proc.alive()
                                   or self.counters().get('messages') == str(self.stream.sent), timeout)
        assert ok and self.proc.alive(), (self.stream.sent, self.counters(), self.proc.output()[-5000:])
        return self.counters()

    def valid_run(self, blocks=30) -> int:
        """A run of valid blocks well after everything sent; returns its first stamp."""
        s = self.stream
        t0 = max(s.clock, s.t_max) + 2_000 * MS
        s.clock = t0
        for k in range(blocks):
            z = [0.01 * math.sin(0.05 * (k * BLOCK + i)) for i in range(BLOCK)]
            self.publish(road_profile(s.clock, PERIOD, s.next_seq(), SPEED, z, [0.0] * BLOCK))
            s.clock += BLOCK * MS
        s.t_max = s.clock
        return t0

    def stop(self):
        self.probe.destroy()
        return self.proc.stopped_cleanly()


@pytest.fixture
def fuzz_node(ros):
    h = NodeUnderFuzz()
    h.valid_run()
    h.settled()
    yield h
    assert h.stop(), h.proc.output()[-5000:]


def _stamp(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


@pytest.mark.ros
@fuzz(8)
@given(data=st.data())
def test_road_blocks_to_the_node_are_counted_and_it_keeps_publishing(fuzz_node, data):
    h, s = fuzz_node, fuzz_node.stream
    before = h.settled()
    log_at = len(h.proc.output())
    lost0, nonfinite0, malformed0 = s.lost, s.nonfinite, s.malformed
    odd_blocks, refused = [], set()
    for _ in range(data.draw(st.integers(5, 25), label='blocks')):
        m, odd = data.draw(road_block(s), label='block')
        h.publish(m)
        if odd:
            odd_blocks.append(sorted(odd))
        if m.speed in REFUSED_SPEEDS and not _malformed(m.sample_period, len(m.elevation), len(m.elevation_rate),
                                                        len(m.distance)):
            refused.add(m.speed)               # (a malformed block is refused before its speed is looked at)
    after = h.settled()
    log = h.proc.output()[log_at:]
    assert 'Traceback' not in log and 'RuntimeWarning' not in log, log[-5000:]
    delta = {k: int(after[k]) - int(before[k]) for k in LOSS + ('messages',)}
    assert int(after['lost']) - int(before['lost']) == s.lost - lost0, (delta, odd_blocks)
    assert delta['dropped_nonfinite'] == s.nonfinite - nonfinite0, (delta, odd_blocks)
    assert delta['dropped_malformed'] == s.malformed - malformed0, (delta, odd_blocks)
    time_odd = any(o.startswith(('stamp', 'period')) for b in odd_blocks for o in b)
    if time_odd:
        assert delta['dropped_backwards'] + delta['resets'] + delta['gaps'] > 0, (delta, odd_blocks)
    full_log = h.proc.output()
    for v in refused:                          # said once per change, with the value
        assert f'road speed {v:g} m/s refused' in full_log, (v, log[-3000:])
    if s.malformed:                            # said (at most every 10 s), with the numbers
        assert 'road/profile block refused: ' in full_log, log[-3000:]
    # the node keeps publishing: a valid run after all that gives finite ride/state blocks
    t0 = h.valid_run()
    assert h.probe.spin_until(lambda: sum(_stamp(m) >= t0 for m in h.states) >= 20, 60.0), \
        (h.counters(), h.proc.output()[-5000:])
    late = [m for m in h.states if _stamp(m) >= t0]
    assert all(np.all(np.isfinite(np.asarray(m.t_z))) and np.all(np.isfinite(np.asarray(m.a_s))) for m in late)
    h.states[:] = h.states[-50:]               # keep the probe's memory flat


# ---------------------------------------------------------------- 3b. minimal cases of the open defects

def _one_bad_block(bad_kw):
    """A fresh node: 20 valid blocks, one bad block, 20 valid blocks; returns (harness, counters)."""
    h = NodeUnderFuzz()
    s = h.stream
    try:
        for _ in range(20):
            h.publish(road_profile(s.clock, PERIOD, s.next_seq(), SPEED, [0.0] * BLOCK, [0.0] * BLOCK))
            s.clock += BLOCK * MS
        kw = dict(t_ns=s.clock, period=PERIOD, seq=s.next_seq(), speed=SPEED, z=[0.0] * BLOCK, zd=[0.0] * BLOCK)
        kw.update(bad_kw)
        h.publish(road_profile(**kw))
        s.clock += BLOCK * MS
        n0 = len(h.states)
        for _ in range(20):
            h.publish(road_profile(s.clock, PERIOD, s.next_seq(), SPEED, [0.0] * BLOCK, [0.0] * BLOCK))
            s.clock += BLOCK * MS
        counters = h.settled(30.0)
        assert h.probe.spin_until(lambda: len(h.states) >= n0 + 15, 30.0), h.proc.output()[-3000:]
        out = h.proc.output()
        assert 'Traceback' not in out and 'RuntimeWarning' not in out, out[-3000:]
        return counters, out
    finally:
        alive = h.proc.alive()
        h.stop()
        assert alive, h.proc.output()[-3000:]


@pytest.mark.ros
@pytest.mark.parametrize('n_rate', [3, 0], ids=['5 and 3', '5 and 0'])
@known_defect('node-length-mismatch')
def test_defect_node_elevation_and_rate_of_different_lengths(ros, n_rate):
    counters, out = _one_bad_block({'zd': [0.0] * n_rate})
    assert counters['dropped_malformed'] == str(BLOCK) and counters['resets'] == '0', counters
    assert f'elevation has {BLOCK} samples but elevation_rate {n_rate}' in out, out[-3000:]


@pytest.mark.ros
@pytest.mark.parametrize('period', [math.nan, 1e300], ids=['nan', '1e300'])
@known_defect('node-period-nonfinite')
def test_defect_node_sample_period_nan(ros, period):
    counters, out = _one_bad_block({'period': period})
    assert counters['resets'] == '0', counters
    assert counters['dropped_malformed'] == str(BLOCK), counters
    assert f'sample_period {period!r} s is outside the allowed range' in out, out[-3000:]
