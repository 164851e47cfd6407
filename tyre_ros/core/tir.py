"""Reader for TYDEX / ADAMS tyre property files (``.tir``) of the Magic Formula family.

Supported: MF 5.2 (``FITTYP`` 6 or 21, and PAC2002 files that have no ``FITTYP``), MF 6.1
(``FITTYP`` 61) and MF 6.2 (``FITTYP`` 62). ``FITTYP`` 5 (MF-Tyre 5.0/5.1) is read as the
MF 5.2 family.

Format handled: ``[SECTION]`` headers, ``KEY = value`` lines in any order, ``$`` and ``!``
comments (whole-line or after a value, never inside quotes), quoted strings, CRLF or LF,
leading whitespace, Fortran ``D`` exponents, table sections such as ``[SHAPE]`` with a
``{radial width}`` header (the rows are kept in ``TirTyre.tables``) and ``[UNITS]``: every
dimensional key is converted to SI once, at load. Magic Formula coefficients are
dimensionless (TNO defines them for SI inputs) and are never converted.

Keys the file does not give take the MF defaults of ``KNOWN_KEYS`` (scaling factors 1,
coefficients 0, a few documented exceptions) and are listed in ``TirTyre.defaulted``;
keys this reader does not know are kept (numbers in ``params``, text in ``strings``) and
listed in ``TirTyre.unknown``. A numeric key takes only an unquoted number: a quoted
value (``PKY1 = '-15'``) is text in this format and is an error, as is any other
non-numeric value. Every problem raises ``TyreModelError`` naming the file and
line; nothing half-loaded is ever returned.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Final

from .errors import TyreModelError

# -- units ---------------------------------------------------------------------------------

#: Factor to SI for each accepted unit name, per [UNITS] key (names compared lower-case).
UNIT_FACTORS: Final[dict[str, dict[str, float]]] = {
    'LENGTH': {'meter': 1.0, 'metre': 1.0, 'm': 1.0, 'meters': 1.0, 'metres': 1.0,
               'mm': 1e-3, 'millimeter': 1e-3, 'millimetre': 1e-3, 'millimeters': 1e-3,
               'cm': 1e-2, 'centimeter': 1e-2, 'centimetre': 1e-2, 'km': 1e3,
               'kilometer': 1e3, 'inch': 0.0254, 'in': 0.0254, 'inches': 0.0254,
               'foot': 0.3048, 'ft': 0.3048, 'feet': 0.3048},
    'FORCE': {'newton': 1.0, 'n': 1.0, 'newtons': 1.0, 'kn': 1e3, 'kilonewton': 1e3,
              'kgf': 9.80665, 'kilogram_force': 9.80665, 'lbf': 4.4482216152605,
              'pound_force': 4.4482216152605},
    'ANGLE': {'radian': 1.0, 'radians': 1.0, 'rad': 1.0, 'degree': math.pi / 180.0,
              'degrees': math.pi / 180.0, 'deg': math.pi / 180.0},
    'MASS': {'kg': 1.0, 'kilogram': 1.0, 'kilograms': 1.0, 'g': 1e-3, 'gram': 1e-3,
             'tonne': 1e3, 'ton': 1e3, 'lbm': 0.45359237, 'pound_mass': 0.45359237,
             'lb': 0.45359237, 'slug': 14.593902937},
    'TIME': {'second': 1.0, 'seconds': 1.0, 'sec': 1.0, 's': 1.0, 'millisecond': 1e-3,
             'ms': 1e-3, 'minute': 60.0, 'min': 60.0, 'hour': 3600.0, 'h': 3600.0},
    'PRESSURE': {'pascal': 1.0, 'pa': 1.0, 'n/m2': 1.0, 'n/m^2': 1.0, 'kpa': 1e3,
                 'kilopascal': 1e3, 'mpa': 1e6, 'megapascal': 1e6, 'bar': 1e5,
                 'mbar': 1e2, 'psi': 6894.757293168, 'atm': 101325.0},
}

# Dimensions: exponents of (LENGTH, FORCE, ANGLE, MASS, TIME, PRESSURE).
_L: Final = (1, 0, 0, 0, 0, 0)
_F: Final = (0, 1, 0, 0, 0, 0)
_A: Final = (0, 0, 1, 0, 0, 0)
_M: Final = (0, 0, 0, 1, 0, 0)
_P: Final = (0, 0, 0, 0, 0, 1)
_V: Final = (1, 0, 0, 0, -1, 0)
_K: Final = (-1, 1, 0, 0, 0, 0)           # N/m
_DAMP: Final = (-1, 1, 0, 0, 1, 0)        # N s/m
_KYAW: Final = (1, 1, -1, 0, 0, 0)        # N m/rad
_INERTIA: Final = (2, 0, 0, 1, 0, 0)      # kg m^2
_ACC: Final = (1, 0, 0, 0, -2, 0)         # m/s^2
_FREQ: Final = (0, 0, 0, 0, -1, 0)        # 1/s
_NONE: Final = (0, 0, 0, 0, 0, 0)
_UNIT_ORDER: Final = ('LENGTH', 'FORCE', 'ANGLE', 'MASS', 'TIME', 'PRESSURE')

# -- known keys: default value and dimension ----------------------------------------------

_INF: Final = math.inf


def _build_known() -> dict[str, tuple[float | None, tuple[int, ...]]]:
    known: dict[str, tuple[float | None, tuple[int, ...]]] = {}

    def add(names: str, default: float | None, dim: tuple[int, ...] = _NONE) -> None:
        for name in names.split():
            known[name] = (default, dim)

    def series(prefix: str, numbers: range | tuple[int, ...], default: float = 0.0) -> None:
        for n in numbers:
            known[f'{prefix}{n}'] = (default, _NONE)

    # [MODEL]
    add('FITTYP USE_MODE N_TIRE_STATES USER_SUB_ID ROAD_DIRECTION FILE_VERSION', 0.0)
    add('HMAX_LOCAL TIME_SWITCH_INTEG', 0.0, (0, 0, 0, 0, 1, 0))
    add('ROAD_INCREMENT', 0.0, _L)
    add('LONGVL', 16.7, _V)
    add('VXLOW', 1.0, _V)
    # [DIMENSION]
    add('UNLOADED_RADIUS', None, _L)
    add('WIDTH RIM_RADIUS RIM_WIDTH', 0.0, _L)
    add('ASPECT_RATIO', 0.0)
    # [OPERATING_CONDITIONS]; INFLPRES defaults to NOMPRES (see _apply_defaults)
    add('INFLPRES NOMPRES', 0.0, _P)
    # [INERTIA]
    add('MASS BELT_MASS', 0.0, _M)
    add('IXX IYY BELT_IXX BELT_IYY', 0.0, _INERTIA)
    add('GRAVITY', -9.81, _ACC)
    # [VERTICAL]
    add('FNOMIN', None, _F)
    add('VERTICAL_STIFFNESS BOTTOM_STIFF', 0.0, _K)
    add('VERTICAL_DAMPING', 0.0, _DAMP)
    add('MC_CONTOUR_A MC_CONTOUR_B BOTTOM_OFFST', 0.0, _L)
    add('BREFF DREFF FREFF Q_V1 Q_V2 Q_FZ1 Q_FZ2 Q_FZ3 Q_FCX Q_FCY Q_FCY2 Q_CAM Q_CAM1 Q_CAM2 '
        'Q_CAM3 Q_FYS1 Q_FYS2 Q_FYS3 PFZ1 Q_RA1 Q_RA2 Q_RB1 Q_RB2 Q_A1 Q_A2', 0.0)
    add('Q_RE0', 1.0)
    # [STRUCTURAL]
    add('LONGITUDINAL_STIFFNESS LATERAL_STIFFNESS', 0.0, _K)
    add('YAW_STIFFNESS', 0.0, _KYAW)
    add('FREQ_LONG FREQ_LAT FREQ_YAW FREQ_WINDUP', 0.0, _FREQ)
    add('DAMP_LONG DAMP_LAT DAMP_YAW DAMP_WINDUP DAMP_RESIDUAL DAMP_VLOW Q_BVX Q_BVT PCFX1 '
        'PCFX2 PCFX3 PCFY1 PCFY2 PCFY3 PCMZ1', 0.0)
    # [CONTACT_PATCH]
    add('ELLIPS_SHIFT ELLIPS_LENGTH ELLIPS_HEIGHT ELLIPS_ORDER ELLIPS_NWIDTH ELLIPS_NLENGTH',
        0.0)
    add('ELLIPS_MAX_STEP', 0.0, _L)
    # ranges: absent means unbounded (nothing is flagged or clipped)
    add('PRESMIN', 0.0, _P)
    add('PRESMAX', _INF, _P)
    add('FZMIN', 0.0, _F)
    add('FZMAX', _INF, _F)
    add('KPUMIN', -_INF)
    add('KPUMAX', _INF)
    add('ALPMIN', -_INF, _A)
    add('ALPMAX', _INF, _A)
    add('CAMMIN', -_INF, _A)
    add('CAMMAX', _INF, _A)
    # [SCALING_COEFFICIENTS]: 1, except LMUV (speed decay of friction: off)
    add('LFZO LCX LMUX LEX LKX LHX LVX LCY LMUY LEY LKY LKYC LKZC LHY LVY LTR LRES LXAL LYKA '
        'LVYKA LS LSGKP LSGAL LGYR LMX LVMX LMY LMP LCZ LGAX LGAY LGAZ LIP LKZ LMZ', 1.0)
    add('LMUV', 0.0)
    # [LONGITUDINAL_COEFFICIENTS]
    add('PCX1 RCX1 REX1 REX2 RHX1', 0.0)
    series('PDX', range(1, 4))
    series('PEX', range(1, 5))
    series('PKX', range(1, 4))
    series('PHX', range(1, 3))
    series('PVX', range(1, 3))
    series('PPX', range(1, 5))
    series('RBX', range(1, 4))
    series('PTX', range(1, 4))
    # [OVERTURNING_COEFFICIENTS]
    series('QSX', range(1, 15))
    add('PPMX1', 0.0)
    # [LATERAL_COEFFICIENTS]; PKY4 = 2 reproduces MF 5.2's sin(2 atan(.)) when absent
    add('PCY1 RCY1 REY1 REY2 RHY1 RHY2', 0.0)
    series('PDY', range(1, 4))
    series('PEY', range(1, 6))
    series('PKY', range(1, 8))
    known['PKY4'] = (2.0, _NONE)
    series('PHY', range(1, 4))
    series('PVY', range(1, 5))
    series('PPY', range(1, 6))
    series('RBY', range(1, 5))
    series('RVY', range(1, 7))
    series('PTY', range(1, 3))
    # [ROLLING_COEFFICIENTS]
    series('QSY', range(1, 9))
    # [ALIGNING_COEFFICIENTS]
    series('QBZ', (1, 2, 3, 4, 5, 6, 9, 10))
    add('QCZ1 PPZ1 PPZ2 QTZ1 MBELT', 0.0)
    series('QDZ', (1, 2, 3, 4, 6, 7, 8, 9, 10, 11))
    series('QEZ', range(1, 6))
    series('QHZ', range(1, 5))
    series('SSZ', range(1, 5))
    # [TURNSLIP_COEFFICIENTS] (read, not used: turn slip is not modelled)
    add('PDXP1 PDXP2 PDXP3 PKYP1 PDYP1 PDYP2 PDYP3 PDYP4 PHYP1 PHYP2 PHYP3 PHYP4 PECP1 '
        'PECP2 QDTP1 QCRP1 QCRP2 QBRP1 QDRP1 QDRP2', 0.0)
    return known


#: Every key the reader knows: ``{KEY: (default or None if required, SI dimension)}``.
KNOWN_KEYS: Final[dict[str, tuple[float | None, tuple[int, ...]]]] = _build_known()

#: Text keys the reader knows (kept in ``TirTyre.strings``; TYRESIDE is not used: no mirroring).
KNOWN_STRING_KEYS: Final[frozenset[str]] = frozenset({
    'FILE_TYPE', 'FILE_FORMAT', 'PROPERTY_FILE_FORMAT', 'TYRESIDE', 'MESSAGES',
    'CONTACT_MODEL', 'FUNCTION_NAME', 'TIRE_VERSION'})

#: Keys a file must give.
REQUIRED_KEYS: Final[tuple[str, ...]] = ('FNOMIN', 'UNLOADED_RADIUS')

_MF52_FITTYP: Final = frozenset({5, 6, 21})
_MF6_KEYS: Final = ('PPX1', 'PPY1', 'PKY6', 'PKY7', 'QSX12', 'Q_RA1', 'PCFX1', 'QDZ10')

_SECTION_RE: Final = re.compile(r'^\[\s*([A-Za-z0-9_ ]+?)\s*\]$')
_KEY_RE: Final = re.compile(r'^([A-Za-z_][A-Za-z0-9_]*)\s*=\s*(.*)$')
_NUMBER_RE: Final = re.compile(r'^[+-]?(\d+\.?\d*|\.\d+)([eEdD][+-]?\d+)?$')


@dataclass(frozen=True, eq=False)
class TirTyre:
    """A loaded property file. Every number in ``params`` is SI; the object is immutable.

    ``params`` holds every known key (given or defaulted) and every unknown numeric key;
    ``strings`` holds text values (TYRESIDE, PROPERTY_FILE_FORMAT...); ``tables`` holds the
    rows of table sections (e.g. ``SHAPE``) and ``table_headers`` their ``{...}`` header.
    Equality is identity (evaluators cache per-tyre constants).
    """

    source: str
    version: str
    fittyp: int
    params: Mapping[str, float]
    strings: Mapping[str, str]
    units: Mapping[str, str]
    tables: Mapping[str, tuple[tuple[float, ...], ...]]
    table_headers: Mapping[str, str]
    defaulted: tuple[str, ...]
    unknown: tuple[str, ...]
    sections: Mapping[str, str] = field(repr=False)

    def __getitem__(self, key: str) -> float:
        try:
            return self.params[key.upper()]
        except KeyError:
            raise TyreModelError('no such numeric key in the property file',
                                 source=self.source, key=key) from None

    def get(self, key: str, default: float | None = None) -> float | None:
        """A parameter value, or ``default`` when the key is neither given nor known."""
        return self.params.get(key.upper(), default)

    def given(self, key: str) -> bool:
        """True when the file itself gives ``key`` (not defaulted)."""
        key = key.upper()
        return key in self.params and key not in self.defaulted

    @property
    def mf52(self) -> bool:
        """True for the MF 5.2 family (FITTYP 5/6/21, PAC2002)."""
        return self.version == '5.2'


def _strip_comment(text: str) -> str:
    """Remove a ``$`` or ``!`` comment that is not inside quotes."""
    quote: str | None = None
    for i, ch in enumerate(text):
        if quote:
            if ch == quote:
                quote = None
        elif ch in '\'"':
            quote = ch
        elif ch in '$!':
            return text[:i]
    return text


def _parse_value(raw: str, *, source: str, line: int, key: str,
                 numeric: bool) -> float | str:
    """One value: a float, or the text of a quoted string or of an unknown key's word.

    ``numeric`` (a known numeric key outside ``[UNITS]``) accepts only an unquoted number:
    a quoted value is text in the TYDEX/ADAMS format (TNO writes numbers unquoted; MFeval's
    ``str2double`` turns ``'-15'`` into NaN), so it is rejected rather than guessed at.
    """
    value = raw.strip()
    if not value:
        raise TyreModelError('missing value after "="', source=source, line=line, key=key)
    if value[0] in '\'"':
        if len(value) < 2 or value[-1] != value[0]:
            raise TyreModelError(f'unterminated quoted string {value!r}', source=source,
                                 line=line, key=key)
        if numeric:
            hint = ('write the number without quotes' if _NUMBER_RE.match(value[1:-1].strip())
                    else 'expected an unquoted number')
            raise TyreModelError(f'value {value} is quoted text, but {key} is a numeric key '
                                 f'({hint})', source=source, line=line, key=key)
        return value[1:-1].strip()
    if _NUMBER_RE.match(value):
        number = float(value.replace('d', 'e').replace('D', 'e'))
        if not math.isfinite(number):
            raise TyreModelError(f'value {value!r} is not finite', source=source, line=line,
                                 key=key)
        return number
    if numeric:
        raise TyreModelError(f'value {value!r} is not a number', source=source, line=line,
                             key=key)
    return value  # unquoted text of an unknown key or a unit name: kept as text


def _unit_factor(dim: tuple[int, ...], factors: Mapping[str, float]) -> float:
    result = 1.0
    for exponent, name in zip(dim, _UNIT_ORDER, strict=True):
        if exponent:
            result *= factors[name] ** exponent
    return result


def _detect_version(fittyp: float | None, strings: Mapping[str, str],
                    numbers: Mapping[str, float], source: str,
                    fittyp_line: int | None) -> tuple[str, int]:
    if fittyp is not None:
        code = int(fittyp)
        if code != fittyp:
            raise TyreModelError(f'FITTYP {fittyp!r} is not an integer', source=source,
                                 line=fittyp_line, key='FITTYP')
        if code in _MF52_FITTYP:
            return '5.2', code
        if code == 61:
            return '6.1', 61
        if code == 62:
            return '6.2', 62
        raise TyreModelError(
            f'FITTYP {code} is not supported (supported: 5, 6, 21 = MF 5.2 family; '
            '61 = MF 6.1; 62 = MF 6.2)', source=source, line=fittyp_line, key='FITTYP')
    fmt = strings.get('PROPERTY_FILE_FORMAT', '').upper().replace('-', '_')
    if fmt in ('MF_62', 'MF62', 'MF6.2'):
        return '6.2', 62
    if fmt in ('MF_61', 'MF61', 'MF6.1'):
        return '6.1', 61
    if fmt.startswith('PAC2002') or fmt in ('MF_05', 'MF_52', 'MF52', 'PAC_MC', 'MF5.2'):
        return '5.2', 6
    if any(k in numbers for k in _MF6_KEYS):
        return '6.1', 61
    return '5.2', 6


def parse_tir(text: str, *, source: str = '<string>') -> TirTyre:
    """Parse the text of a property file; raise ``TyreModelError`` on any problem."""
    section: str | None = None
    numbers: dict[str, float] = {}
    strings: dict[str, str] = {}
    units: dict[str, str] = {}
    key_section: dict[str, str] = {}
    key_line: dict[str, int] = {}
    tables: dict[str, list[tuple[float, ...]]] = {}
    headers: dict[str, str] = {}
    for number, raw_line in enumerate(text.splitlines(), start=1):
        line = _strip_comment(raw_line.replace('\ufeff', '')).strip()
        if not line:
            continue
        match = _SECTION_RE.match(line)
        if match:
            section = match.group(1).strip().upper()
            continue
        if line.startswith('['):
            raise TyreModelError(f'malformed section header {line!r}', source=source,
                                 line=number)
        if section is None:
            raise TyreModelError(f'line outside any [SECTION]: {line!r}', source=source,
                                 line=number)
        if line.startswith('{'):
            if not line.endswith('}'):
                raise TyreModelError(f'malformed table header {line!r}', source=source,
                                     line=number)
            headers[section] = line[1:-1].strip()
            tables.setdefault(section, [])
            continue
        match = _KEY_RE.match(line)
        if match is None:
            if section in tables:
                try:
                    row = tuple(float(v) for v in line.split())
                except ValueError:
                    raise TyreModelError(f'bad table row {line!r} in [{section}]',
                                         source=source, line=number) from None
                tables[section].append(row)
                continue
            raise TyreModelError(f'expected KEY = value, got {line!r}', source=source,
                                 line=number)
        key = match.group(1).upper()
        if section == 'UNITS':
            value = _parse_value(match.group(2), source=source, line=number, key=key,
                                 numeric=False)
            units[key] = str(value)
            continue
        value = _parse_value(match.group(2), source=source, line=number, key=key,
                             numeric=key in KNOWN_KEYS)
        if isinstance(value, str):
            strings[key] = value
            numbers.pop(key, None)
        else:
            numbers[key] = value
            strings.pop(key, None)
        key_section[key] = section
        key_line[key] = number

    # [UNITS] -> SI factors
    factors = {name: 1.0 for name in _UNIT_ORDER}
    for name, unit in units.items():
        table = UNIT_FACTORS.get(name)
        if table is None:
            continue  # an unknown unit kind (e.g. TEMPERATURE): no key uses it
        factor = table.get(unit.strip().lower())
        if factor is None:
            raise TyreModelError(f'unknown unit {unit!r} (known: {", ".join(table)})',
                                 source=source, key=f'UNITS.{name}')
        factors[name] = factor
    for key, value in list(numbers.items()):
        known = KNOWN_KEYS.get(key)
        if known is not None and any(known[1]):
            numbers[key] = value * _unit_factor(known[1], factors)

    for key in REQUIRED_KEYS:
        if key not in numbers:
            raise TyreModelError(f'required key {key} is missing', source=source, key=key)
    for key in ('FNOMIN', 'UNLOADED_RADIUS', 'LONGVL', 'NOMPRES'):
        if key in numbers and not numbers[key] > 0.0:
            raise TyreModelError(f'value {numbers[key]:g} must be > 0', source=source,
                                 line=key_line[key], key=key)
    if 'VXLOW' in numbers and numbers['VXLOW'] < 0.0:
        raise TyreModelError('value must be >= 0', source=source, line=key_line['VXLOW'],
                             key='VXLOW')
    for lo, hi in (('FZMIN', 'FZMAX'), ('KPUMIN', 'KPUMAX'), ('ALPMIN', 'ALPMAX'),
                   ('CAMMIN', 'CAMMAX'), ('PRESMIN', 'PRESMAX')):
        if lo in numbers and hi in numbers and numbers[lo] > numbers[hi]:
            raise TyreModelError(f'{lo} = {numbers[lo]:g} exceeds {hi} = {numbers[hi]:g}',
                                 source=source, line=key_line[lo], key=lo)

    fittyp = numbers.get('FITTYP')
    version, code = _detect_version(fittyp, strings, numbers, source, key_line.get('FITTYP'))

    unknown = tuple(sorted(k for k in (*numbers, *strings)
                          if k not in KNOWN_KEYS and k not in KNOWN_STRING_KEYS))
    defaulted: list[str] = []
    params = dict(numbers)
    for key, (default, _dim) in KNOWN_KEYS.items():
        if key not in params:
            if key == 'INFLPRES' and 'NOMPRES' in numbers:
                default = numbers['NOMPRES']
            assert default is not None  # required keys were checked above
            params[key] = default
            defaulted.append(key)
    params['FITTYP'] = float(code)
    return TirTyre(
        source=source, version=version, fittyp=code,
        params=MappingProxyType(params), strings=MappingProxyType(strings),
        units=MappingProxyType(units),
        tables=MappingProxyType({k: tuple(v) for k, v in tables.items()}),
        table_headers=MappingProxyType(headers), defaulted=tuple(defaulted),
        unknown=unknown, sections=MappingProxyType(key_section))


def load_tir(path: str | Path) -> TirTyre:
    """Read and parse a ``.tir`` file (any line endings; UTF-8 or Latin-1 text)."""
    file = Path(path)
    try:
        data = file.read_bytes()
    except OSError as exc:
        raise TyreModelError(f'cannot read property file: {exc.strerror}',
                             source=str(file)) from None
    try:
        text = data.decode('utf-8')
    except UnicodeDecodeError:
        text = data.decode('latin-1')
    return parse_tir(text, source=str(file))
