"""The .tir property-file reader: formats, units, defaults, errors."""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tyre_ros.core.errors import TyreModelError
from tyre_ros.core.magic_formula import evaluate_mf
from tyre_ros.core.tir import KNOWN_KEYS, TirTyre, load_tir, parse_tir

REPO = Path(__file__).resolve().parents[1]
REFDATA = REPO.parent / 'shared' / 'refdata'
MFEVAL_TIR = REFDATA / 'mfeval' / 'MagicFormula61_Parameters.tir'
TIR_DIR = REFDATA / 'tir'
CONFIG_TIR = REPO / 'config' / 'tyres' / 'pacejka2012_205_60R15.tir'


def _need(path: Path) -> Path:
    if not path.exists():
        pytest.skip(f'reference data not available: {path}')
    return path


def _ref_files() -> list[Path]:
    files = sorted(TIR_DIR.glob('*.tir')) + sorted(MFEVAL_TIR.parent.glob('*.tir'))
    if not files:
        pytest.skip(f'reference data not available: {REFDATA}')
    return files


MINIMAL = '''[MODEL]
FITTYP = 61
[DIMENSION]
UNLOADED_RADIUS = 0.3
[VERTICAL]
FNOMIN = 4000
'''


# -- the reference files ------------------------------------------------------------------

def test_every_reference_file_loads_with_its_version() -> None:
    versions = {p.name: load_tir(p).version for p in _ref_files()}
    expected = {
        'ExternData_sample_MF61_205_60R15.tir': '6.1',
        'MagicFormula62_Parameters.tir': '6.2',
        'Sedan_Pac02Tire.tir': '5.2',
        'MagicFormula61_Parameters.tir': '6.1',
    }
    for name, version in expected.items():
        if name in versions:
            assert versions[name] == version, name


def test_pac2002_without_fittyp_keeps_the_shape_table() -> None:
    tyre = load_tir(_need(TIR_DIR / 'Sedan_Pac02Tire.tir'))
    assert tyre.version == '5.2' and tyre.mf52
    assert tyre.given('FNOMIN') and tyre['FNOMIN'] == 4850.0
    assert not tyre.given('FITTYP')
    assert tyre.table_headers['SHAPE'] == 'radial width'
    assert tyre.tables['SHAPE'] == ((1.0, 0.0), (1.0, 0.4), (1.0, 0.9), (0.9, 1.0))
    assert tyre.strings['PROPERTY_FILE_FORMAT'] == 'PAC2002'
    assert tyre['LFZO'] == pytest.approx(0.81)


def test_lf_file_with_leading_spaces_and_mixed_case_strings() -> None:
    tyre = load_tir(_need(TIR_DIR / 'ExternData_sample_MF61_205_60R15.tir'))
    assert tyre.units['LENGTH'] == 'meter' and tyre.units['FORCE'] == 'Newton'
    assert tyre.strings['TYRESIDE'] == 'Left'
    assert tyre['UNLOADED_RADIUS'] == 0.3135
    assert tyre['FNOMIN'] == 4000.0
    assert tyre['PKY1'] == -15.324


def test_mfeval_file_values() -> None:
    tyre = load_tir(_need(MFEVAL_TIR))
    assert tyre.fittyp == 61
    assert tyre['FNOMIN'] == 6752.0
    assert tyre['QSX1'] == 0.00062469
    assert tyre['PKY1'] == -28.3155
    assert tyre['INFLPRES'] == 260000.0
    assert 'TYRESIDE' not in tyre.unknown


def test_crlf_and_lf_give_the_same_tyre() -> None:
    data = _need(MFEVAL_TIR).read_bytes().decode('utf-8')
    assert '\r\n' in data
    crlf = parse_tir(data, source='crlf')
    lf = parse_tir(data.replace('\r\n', '\n'), source='lf')
    cr_only = parse_tir(data.replace('\r\n', '\r'), source='cr')
    assert dict(crlf.params) == dict(lf.params) == dict(cr_only.params)
    assert crlf.defaulted == lf.defaulted


def test_own_config_file_loads_with_nothing_unknown() -> None:
    tyre = load_tir(CONFIG_TIR)
    assert tyre.version == '6.1'
    assert tyre.unknown == ()
    assert tyre['PKY1'] == -15.0 and tyre['FNOMIN'] == 4000.0


# -- syntax ----------------------------------------------------------------------------------

def test_comments_quotes_and_exponents() -> None:
    text = MINIMAL + '''$ a whole-line comment
! another one
[LATERAL_COEFFICIENTS]
   PKY1 = -2.5D+01   $ Fortran exponent, inline comment
PKY2=1.5!no spaces
[MODEL]
TYRESIDE = 'LE$FT!'   $ comment characters inside quotes are text
MY_FLAG = yes
'''
    tyre = parse_tir(text)
    assert tyre['PKY1'] == -25.0 and tyre['PKY2'] == 1.5
    assert tyre.strings['TYRESIDE'] == 'LE$FT!'
    assert tyre.strings['MY_FLAG'] == 'yes'
    assert 'MY_FLAG' in tyre.unknown


def test_keys_are_case_insensitive_and_order_free() -> None:
    tyre = parse_tir('[vertical]\nfnomin = 3000\n[dimension]\nunloaded_radius = 0.25\n')
    assert tyre['FNOMIN'] == 3000.0 and tyre['unloaded_radius'] == 0.25
    assert tyre.version == '5.2'  # no FITTYP, no MF 6 keys


@settings(max_examples=25, deadline=None)
@given(st.permutations(['FITTYP = 62', 'UNLOADED_RADIUS = 0.31', 'FNOMIN = 4100',
                        'PKY1 = -20', 'LMUX = 0.9', 'CAMMAX = 0.1']))
def test_key_order_does_not_matter(lines: list[str]) -> None:
    tyre = parse_tir('[ANY]\n' + '\n'.join(lines) + '\n')
    assert tyre.version == '6.2'
    assert (tyre['UNLOADED_RADIUS'], tyre['FNOMIN'], tyre['PKY1'], tyre['LMUX']) == (
        0.31, 4100.0, -20.0, 0.9)


def test_version_detection_without_fittyp() -> None:
    assert parse_tir(MINIMAL.replace('FITTYP = 61', "PROPERTY_FILE_FORMAT = 'MF_62'")
                     ).version == '6.2'
    assert parse_tir(MINIMAL.replace('FITTYP = 61', 'PPY1 = 0.3')).version == '6.1'
    assert parse_tir(MINIMAL.replace('FITTYP = 61', "PROPERTY_FILE_FORMAT = 'PAC2002'")
                     ).version == '5.2'
    for code, version in ((6, '5.2'), (21, '5.2'), (5, '5.2'), (61, '6.1'), (62, '6.2')):
        assert parse_tir(MINIMAL.replace('61', str(code))).version == version


# -- defaults ----------------------------------------------------------------------------------

def test_defaults_and_defaulted_list() -> None:
    tyre = parse_tir(MINIMAL + '[SCALING_COEFFICIENTS]\nLMUY = 0.8\nFOO_BAR = 3\n')
    assert tyre['LMUX'] == 1.0 and 'LMUX' in tyre.defaulted
    assert tyre['LMUY'] == 0.8 and 'LMUY' not in tyre.defaulted
    assert tyre['PKY4'] == 2.0 and tyre['PCX1'] == 0.0 and tyre['LMUV'] == 0.0
    assert tyre['FZMAX'] == math.inf and tyre['KPUMIN'] == -math.inf
    assert tyre['FOO_BAR'] == 3.0 and tyre.unknown == ('FOO_BAR',)
    assert set(tyre.defaulted) | set(KNOWN_KEYS) == set(KNOWN_KEYS)
    assert 'FNOMIN' not in tyre.defaulted
    assert tyre.get('NOT_A_KEY') is None
    with pytest.raises(TyreModelError, match='NOT_A_KEY'):
        _ = tyre['NOT_A_KEY']


def test_inflpres_defaults_to_nompres() -> None:
    tyre = parse_tir(MINIMAL + '[OPERATING_CONDITIONS]\nNOMPRES = 2.1e5\n')
    assert tyre['INFLPRES'] == 2.1e5 and 'INFLPRES' in tyre.defaulted


def test_tyre_is_frozen() -> None:
    tyre = parse_tir(MINIMAL)
    assert isinstance(tyre, TirTyre)
    with pytest.raises(dataclasses.FrozenInstanceError):
        tyre.version = '5.2'  # type: ignore[misc]
    with pytest.raises(TypeError):
        tyre.params['FNOMIN'] = 1.0  # type: ignore[index]


# -- units ------------------------------------------------------------------------------------

#: dimensionless coefficients: the same in both unit systems
UNITLESS_COEFFICIENTS = '''[LATERAL_COEFFICIENTS]
PKY1 = -15
PKY2 = 2
PCY1 = 1.3
PDY1 = 1
[LONGITUDINAL_COEFFICIENTS]
PCX1 = 1.6
PDX1 = 1
PKX1 = 16
'''

SI_FILE = '''[UNITS]
LENGTH = 'meter'
FORCE = 'newton'
ANGLE = 'radian'
PRESSURE = 'pascal'
MASS = 'kg'
TIME = 'second'
[MODEL]
FITTYP = 61
LONGVL = 16.7
VXLOW = 1.0
[DIMENSION]
UNLOADED_RADIUS = 0.3135
WIDTH = 0.205
[OPERATING_CONDITIONS]
NOMPRES = 220000
INFLPRES = 240000
[INERTIA]
MASS = 9.3
[VERTICAL]
FNOMIN = 4000
VERTICAL_STIFFNESS = 200000
[SLIP_ANGLE_RANGE]
ALPMIN = -0.2617993877991494
ALPMAX = 0.2617993877991494
[VERTICAL_FORCE_RANGE]
FZMAX = 8000
''' + UNITLESS_COEFFICIENTS

MM_FILE = '''[UNITS]
LENGTH = 'mm'
FORCE = 'kN'
ANGLE = 'deg'
PRESSURE = 'kPa'
MASS = 'gram'
TIME = 'second'
[MODEL]
FITTYP = 61
LONGVL = 16700
VXLOW = 1000
[DIMENSION]
UNLOADED_RADIUS = 313.5
WIDTH = 205
[OPERATING_CONDITIONS]
NOMPRES = 220
INFLPRES = 240
[INERTIA]
MASS = 9300
[VERTICAL]
FNOMIN = 4
VERTICAL_STIFFNESS = 0.2
[SLIP_ANGLE_RANGE]
ALPMIN = -15
ALPMAX = 15
[VERTICAL_FORCE_RANGE]
FZMAX = 8
''' + UNITLESS_COEFFICIENTS


def test_units_are_converted_to_si_once(tmp_path: Path) -> None:
    (tmp_path / 'si.tir').write_text(SI_FILE)
    (tmp_path / 'mm.tir').write_text(MM_FILE)
    si = load_tir(tmp_path / 'si.tir')
    mm = load_tir(tmp_path / 'mm.tir')
    assert set(si.params) == set(mm.params)
    for key, value in si.params.items():
        assert mm.params[key] == pytest.approx(value, rel=1e-12, abs=1e-15), key
    # coefficients are dimensionless: never converted
    assert mm['PKY1'] == -15.0 and mm['PCX1'] == 1.6
    kw = dict(vx=20.0, slip=np.linspace(-0.2, 0.2, 11), alpha=0.05, fz=4000.0)
    a, b = evaluate_mf(si, **kw), evaluate_mf(mm, **kw)  # type: ignore[arg-type]
    for name, col in a.columns().items():
        np.testing.assert_allclose(b.columns()[name], col, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize(('unit', 'factor'), [('bar', 1e5), ('psi', 6894.757293168),
                                              ('kPa', 1e3), ('Pa', 1.0)])
def test_pressure_units(unit: str, factor: float) -> None:
    tyre = parse_tir(f"[UNITS]\nPRESSURE = '{unit}'\n" + MINIMAL
                     + '[OPERATING_CONDITIONS]\nNOMPRES = 2.5\n')
    assert tyre['NOMPRES'] == pytest.approx(2.5 * factor)


def test_unknown_unit_is_an_error() -> None:
    with pytest.raises(TyreModelError, match="unknown unit 'furlong'"):
        parse_tir("[UNITS]\nLENGTH = 'furlong'\n" + MINIMAL, source='u.tir')


# -- errors -----------------------------------------------------------------------------------

@pytest.mark.parametrize(('text', 'line', 'message'), [
    (MINIMAL + 'PKY1 = 1.2.3\n', 7, "value '1.2.3' is not a number"),
    ('FNOMIN = 4000\n' + MINIMAL, 1, 'line outside any'),
    (MINIMAL + 'this is not a key line\n', 7, 'expected KEY = value'),
    (MINIMAL + 'PKY1 =\n', 7, 'missing value'),
    (MINIMAL + "TYRESIDE = 'LEFT\n", 7, 'unterminated'),
    (MINIMAL + '[BROKEN\n', 7, 'malformed section header'),
    (MINIMAL.replace('61', '99'), 2, 'FITTYP 99 is not supported'),
    (MINIMAL.replace('4000', '-4000'), 6, 'must be > 0'),
    (MINIMAL + '[VERTICAL_FORCE_RANGE]\nFZMIN = 500\nFZMAX = 100\n', 8, 'exceeds FZMAX'),
    (MINIMAL + '[SHAPE]\n{radial width}\n1.0 x\n', 9, 'bad table row'),
])
def test_malformed_files_name_file_and_line(text: str, line: int, message: str) -> None:
    with pytest.raises(TyreModelError, match=message) as info:
        parse_tir(text, source='bad.tir')
    assert info.value.line == line
    assert info.value.source == 'bad.tir'
    assert f'bad.tir:{line}' in str(info.value)


@pytest.mark.parametrize('key', ['FNOMIN', 'UNLOADED_RADIUS'])
def test_missing_required_key(key: str, tmp_path: Path) -> None:
    lines = [ln for ln in MINIMAL.splitlines() if not ln.startswith(key)]
    path = tmp_path / 'missing.tir'
    path.write_text('\n'.join(lines) + '\n')
    with pytest.raises(TyreModelError, match=f'required key {key} is missing') as info:
        load_tir(path)
    assert info.value.key == key and str(path) in str(info.value)


def test_unreadable_file() -> None:
    with pytest.raises(TyreModelError, match='cannot read'):
        load_tir('/nonexistent/dir/x.tir')


# -- quoted and non-numeric values of numeric keys (issue 13 item 11) -----------------------

def _numeric_lines(text: str) -> list[tuple[int, str, str]]:
    """(line number, key, value) of every known numeric key outside [UNITS] in ``text``."""
    found = []
    section = ''
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.split('$')[0].split('!')[0].strip()
        if line.startswith('['):
            section = line.strip('[]').strip().upper()
        elif '=' in line and section != 'UNITS':
            key, value = (part.strip() for part in line.split('=', 1))
            if key.upper() in KNOWN_KEYS:
                found.append((number, key.upper(), value))
    return found


def _mutate(text: str, number: int, new_value: str) -> str:
    lines = text.splitlines(keepends=True)
    key = lines[number - 1].split('=', 1)[0]
    lines[number - 1] = f'{key}= {new_value}   $ mutated\n'
    return ''.join(lines)


def _mutation_sources() -> list[Path]:
    return [CONFIG_TIR] + [p for p in (MFEVAL_TIR, TIR_DIR / 'Sedan_Pac02Tire.tir',
                                       TIR_DIR / 'MagicFormula62_Parameters.tir') if p.exists()]


@pytest.mark.parametrize('source', _mutation_sources(), ids=lambda p: p.name)
@pytest.mark.parametrize('quote', ["'", '"'])
def test_quoted_number_of_a_numeric_key_is_rejected_with_file_line_key_value(
        source: Path, quote: str, tmp_path: Path) -> None:
    """Every numeric key of the shipped and reference files, its value quoted, in a copy
    written to disk: a TyreModelError naming file:line, the key and the value (never a
    silent fallback to the default, never 'required key missing')."""
    text = source.read_text(encoding='latin-1')
    lines = _numeric_lines(text)
    assert len(lines) > 50
    for number, key, value in lines:
        path = tmp_path / f'{source.stem}_{number}.tir'
        quoted = f'{quote}{value}{quote}'
        path.write_text(_mutate(text, number, quoted), encoding='latin-1')
        with pytest.raises(TyreModelError, match='is quoted text') as info:
            load_tir(path)
        err = info.value
        assert (err.source, err.line, err.key) == (str(path), number, key)
        assert f'{path}:{number}: {key}: value {quoted}' in str(err)
        assert 'without quotes' in str(err)


@pytest.mark.parametrize('bad', ["'abc'", 'abc', "''", '"1,5"', '1,5', '0x10', 'nan', 'inf',
                                 '1e999', "'-'", '--1', '1e', 'D3'])
@pytest.mark.parametrize('key', ['PKY1', 'FNOMIN', 'UNLOADED_RADIUS', 'LONGVL', 'FITTYP',
                                 'FZMAX', 'VERTICAL_STIFFNESS'])
def test_non_numeric_value_of_a_numeric_key_names_file_line_key_value(
        key: str, bad: str, tmp_path: Path) -> None:
    text = CONFIG_TIR.read_text()
    number = next(n for n, k, _v in _numeric_lines(text) if k == key)
    path = tmp_path / 'mutated.tir'
    path.write_text(_mutate(text, number, bad))
    with pytest.raises(TyreModelError) as info:
        load_tir(path)
    err = info.value
    assert (err.source, err.line, err.key) == (str(path), number, key)
    assert str(err).startswith(f'{path}:{number}: {key}: value ')
    assert bad in str(err)


def test_the_issue_reproducers() -> None:
    """PKY1 = '-15' used to load with PKY1 = 0 (Fy = 0, status ok); FNOMIN = '4000' used to
    report 'required key FNOMIN is missing'."""
    with pytest.raises(TyreModelError, match=r"bad\.tir:8: PKY1: value '-15' is quoted"):
        parse_tir(MINIMAL + "[LATERAL_COEFFICIENTS]\nPKY1 = '-15'\n", source='bad.tir')
    with pytest.raises(TyreModelError, match=r"bad\.tir:6: FNOMIN: value '4000' is quoted"):
        parse_tir(MINIMAL.replace('4000', "'4000'"), source='bad.tir')


def test_text_values_stay_text() -> None:
    """Quotes still make text for text keys, unknown keys and [UNITS] (quoted or not)."""
    text = ("[UNITS]\nLENGTH = mm\nFORCE = 'kN'\nMASS = kg\n" + MINIMAL.replace('0.3', '300')
            .replace('4000', '4') + "[MODEL]\nTYRESIDE = 'LEFT'\nMY_NOTE = '-15'\n")
    tyre = parse_tir(text)
    assert tyre['UNLOADED_RADIUS'] == pytest.approx(0.3) and tyre['FNOMIN'] == 4000.0
    assert tyre.strings['TYRESIDE'] == 'LEFT' and tyre.strings['MY_NOTE'] == '-15'
    assert tyre.units == {'LENGTH': 'mm', 'FORCE': 'kN', 'MASS': 'kg'}


@settings(max_examples=60, deadline=None)
@given(st.data())
def test_random_value_mutations_never_load_a_silent_default(data: st.DataObject) -> None:
    """Any text put in place of a numeric value either parses as that number or raises
    TyreModelError at that line: the key never silently takes another value."""
    text = CONFIG_TIR.read_text()
    number, key, _value = data.draw(st.sampled_from(_numeric_lines(text)))
    words = st.text(st.characters(blacklist_categories=('Cs', 'Cc'), blacklist_characters='$!'),
                    min_size=1, max_size=12)
    numbers = st.one_of(st.floats(allow_nan=False, allow_infinity=False).map(repr),
                        st.integers(-10**6, 10**6).map(str))
    quoted = numbers.map(lambda v: f"'{v}'")
    new = data.draw(st.one_of(words, numbers, quoted).filter(lambda v: v.strip() != ''))
    stripped = new.strip()
    is_number = re.fullmatch(r'[+-]?(\d+\.?\d*|\.\d+)([eEdD][+-]?\d+)?', stripped) is not None
    try:
        tyre = parse_tir(_mutate(text, number, new), source='m.tir')
    except TyreModelError as err:
        assert err.source == 'm.tir'
        if not is_number:  # a number may break a cross-key rule (FZMIN > FZMAX) elsewhere
            assert (err.line, err.key) == (number, key)
        return
    assert is_number
    assert tyre.given(key)
    if not any(KNOWN_KEYS[key][1]) and key != 'FITTYP':  # dimensionless: stored as written
        assert tyre[key] == float(stripped.replace('d', 'e').replace('D', 'e'))
